"""`lift data fetch NAME`: real light fields downloaded from their pinned sources and checked.

The catalogue is `real_data.json` beside this module: per dataset a base URL (a pinned commit of a
public repository), a licence line and every file with its SHA-256 and size. A fetch

1. downloads each file into `DEST/.NAME.partial/` as `FILE.part`, resuming a partial one with an
   HTTP range request (a server that ignores ranges sends it whole again);
2. checks its size and SHA-256 and only then renames it to `FILE`; a mismatch deletes the download
   and stops with one line (nothing half-written is ever kept under a final name);
3. once every file is there, opens the folder as `lift info --check` does, then renames the partial
   folder to `DEST/NAME` in one step.

A rerun skips files already verified, so an interrupted fetch resumes. `mirror` replaces the
official URLs by MIRROR/path/FILE (the layout of ../shared/data/real/), which is how the tests serve
it from the loopback address.
"""

from __future__ import annotations

import hashlib
import http.client
import json
import shutil
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from ..errors import LiftDataError

CATALOGUE = Path(__file__).with_name("real_data.json")
CHUNK = 1 << 20


def catalogue() -> dict:
    return json.loads(CATALOGUE.read_text())


@dataclass(frozen=True)
class RemoteFile:
    name: str
    url: str
    sha256: str
    size: int


def dataset_files(name: str, mirror: str | None = None) -> list[RemoteFile]:
    """The files of dataset `name` with their URLs (official, or under `mirror`)."""
    cat = catalogue()
    entry = cat["datasets"].get(name)
    if entry is None:
        family = name.split("/")[0]
        if family in cat.get("elsewhere", {}):
            raise LiftDataError(cat["elsewhere"][family])
        known = ", ".join(sorted(cat["datasets"]))
        raise LiftDataError(f"no dataset named {name!r}; known: {known} (lift data list)")
    overrides = entry.get("url_overrides", {})
    base = mirror.rstrip("/") + "/" + entry["path"] + "/" if mirror else entry["url"]
    return [RemoteFile(f["name"], base + f["name"] if mirror else overrides.get(f["name"], base + f["name"]),
                       f["sha256"], int(f["bytes"])) for f in entry["files"]]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def _download(remote: RemoteFile, part: Path, timeout: float) -> None:
    """Append the rest of `remote` to `part` (a range request from its current size)."""
    have = part.stat().st_size if part.exists() else 0
    if have > remote.size:
        part.unlink()
        have = 0
    if have == remote.size:
        return
    request = urllib.request.Request(remote.url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            resumed = have and response.status == 206
            with open(part, "ab" if resumed else "wb") as fh:
                shutil.copyfileobj(response, fh, CHUNK)
    except urllib.error.HTTPError as exc:
        raise LiftDataError(f"cannot download {remote.url}: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, http.client.HTTPException, OSError, TimeoutError) as exc:
        reason = getattr(exc, "reason", exc)
        raise LiftDataError(f"cannot download {remote.url} ({reason}); rerun to resume "
                            f"(what arrived is kept in {part.parent})") from None


def fetch(name: str, dest: str | Path = "data/real", mirror: str | None = None, timeout: float = 60.0,
          log=print) -> Path:
    """Download dataset `name` into `dest`/`name`, verified file by file, then checked as a light field.
    Returns the folder. Already there (a completed fetch): returned as it is, nothing downloaded."""
    from .. import load_lightfield

    files = dataset_files(name, mirror)
    dest = Path(dest)
    final = dest / name
    if final.is_dir():
        log(f"{final} is already here")
        return final
    partial = final.parent / f".{final.name}.partial"
    partial.mkdir(parents=True, exist_ok=True)
    total = sum(f.size for f in files)
    done_bytes = 0
    for i, remote in enumerate(files, 1):
        target = partial / remote.name
        if target.is_file() and target.stat().st_size == remote.size and _sha256(target) == remote.sha256:
            done_bytes += remote.size
            continue
        target.unlink(missing_ok=True)
        part = partial / f"{remote.name}.part"
        _download(remote, part, timeout)
        size = part.stat().st_size
        if size < remote.size:  # the connection ended early: keep what came, a rerun asks for the rest
            raise LiftDataError(f"the transfer of {remote.name} stopped after {size} of {remote.size} bytes; "
                                f"rerun to resume (what arrived is kept in {partial})", remote.url)
        digest = _sha256(part) if size == remote.size else None
        if digest != remote.sha256:
            part.unlink()
            what = f"{size} bytes, expected {remote.size}" if digest is None else \
                f"SHA-256 {digest[:12]}…, expected {remote.sha256[:12]}…"
            raise LiftDataError(f"{remote.name} of {name} does not match the catalogue ({what}): the source "
                                f"changed or the transfer was corrupted; the download was deleted", remote.url)
        part.rename(target)
        done_bytes += remote.size
        log(f"[{i}/{len(files)}] {remote.name} ({done_bytes / total:.0%} of {total / 1e6:.0f} MB)")
    stray = sorted(p.name for p in partial.iterdir() if p.name not in {f.name for f in files})
    for s in stray:  # leftovers of another catalogue version
        (partial / s).unlink()
    try:
        load_lightfield(partial)
    except LiftDataError as exc:
        raise LiftDataError(f"the downloaded files of {name} do not open as a light field ({exc})", partial) from None
    partial.rename(final)
    log(f"{name}: {len(files)} files, {total / 1e6:.0f} MB, checked, in {final}")
    return final
