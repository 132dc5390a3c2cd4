"""`lift data fetch` end to end against a mirror on the loopback address (a copy of
../shared/data/real/ served by a range-capable HTTP server): a whole fetch, a transfer cut short and
resumed with a range request, a server that ignores ranges, a file that fails its checksum. Nothing
half-written is ever left under a final name."""

from __future__ import annotations

import hashlib
import http.server
import json
import threading
from pathlib import Path

import pytest

from lift_nb.errors import LiftDataError
from lift_nb.io.fetch import catalogue, fetch

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
pytestmark = pytest.mark.skipif(not (REAL / "epinet_lytro" / "2067").is_dir(), reason=f"no real data at {REAL}")
NAME = "lytro/2067"


class Mirror(http.server.ThreadingHTTPServer):
    """Serves REAL; `cut` {file: n} sends the full length header but only n bytes once; `corrupt`
    {file} flips a byte; `ranges` False ignores Range headers; `requests` records (file, Range)."""

    def __init__(self):
        super().__init__(("127.0.0.1", 0), Handler)
        self.cut, self.corrupt, self.ranges, self.requests = {}, set(), True, []


class Handler(http.server.BaseHTTPRequestHandler):
    def log_message(self, *args):
        pass

    def do_GET(self):
        srv = self.server
        path = REAL / self.path.lstrip("/")
        name = path.name
        srv.requests.append((name, self.headers.get("Range")))
        if not path.is_file():
            self.send_error(404)
            return
        data = bytearray(path.read_bytes())
        if name in srv.corrupt:
            data[len(data) // 2] ^= 0xFF
        start, status = 0, 200
        rng = self.headers.get("Range")
        if rng and srv.ranges:
            start, status = int(rng.split("=")[1].split("-")[0]), 206
        body = bytes(data[start:])
        self.send_response(status)
        self.send_header("Content-Length", str(len(body)))
        if status == 206:
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        self.end_headers()
        n = srv.cut.pop(name, None)
        self.wfile.write(body[:n] if n is not None else body)
        if n is not None:
            self.close_connection = True


@pytest.fixture
def mirror():
    srv = Mirror()
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    srv.url = f"http://127.0.0.1:{srv.server_address[1]}"
    yield srv
    srv.shutdown()
    srv.server_close()


def _files():
    return catalogue()["datasets"][NAME]["files"]


def _check_complete(folder: Path):
    for f in _files():
        assert hashlib.sha256((folder / f["name"]).read_bytes()).hexdigest() == f["sha256"]
    assert not list(folder.parent.glob(".*.partial"))


def test_fetch_from_a_mirror_gives_the_verified_light_field(mirror, tmp_path):
    from lift_nb import load_lightfield

    folder = fetch(NAME, dest=tmp_path, mirror=mirror.url, log=lambda s: None)
    assert folder == tmp_path / NAME
    _check_complete(folder)
    lf = load_lightfield(folder)
    assert (lf.S, lf.T, lf.W, lf.H) == (9, 9, 552, 383)
    # a second fetch finds it and downloads nothing
    n = len(mirror.requests)
    assert fetch(NAME, dest=tmp_path, mirror=mirror.url, log=lambda s: None) == folder and len(mirror.requests) == n


@pytest.mark.parametrize("server_ranges", [True, False], ids=["range-request", "server-ignores-ranges"])
def test_a_cut_transfer_resumes(mirror, tmp_path, server_ranges):
    victim = _files()[10]["name"]
    mirror.cut[victim] = 1000
    with pytest.raises(LiftDataError) as err:
        fetch(NAME, dest=tmp_path, mirror=mirror.url, timeout=10, log=lambda s: None)
    assert "rerun to resume" in str(err.value) and "\n" not in str(err.value)
    partial = tmp_path / "lytro" / ".2067.partial"
    assert not (tmp_path / NAME).exists() and not (partial / victim).exists()
    assert (partial / f"{victim}.part").stat().st_size == 1000
    already = {f["name"] for f in _files()[:10]}
    assert all((partial / n).is_file() for n in already)
    mirror.ranges = server_ranges
    mirror.requests.clear()
    fetch(NAME, dest=tmp_path, mirror=mirror.url, log=lambda s: None)
    _check_complete(tmp_path / NAME)
    asked = dict(mirror.requests)
    assert asked[victim] == "bytes=1000-"  # resumed where it stopped
    assert not already & set(asked)  # verified files are not fetched again


def test_a_checksum_mismatch_is_one_line_and_keeps_nothing(mirror, tmp_path, capsys):
    from lift_nb.cli import main

    victim = _files()[3]["name"]
    mirror.corrupt.add(victim)
    rc = main(["data", "fetch", NAME, "--dest", str(tmp_path), "--mirror", mirror.url, "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "does not match the catalogue (SHA-256" in err[0] and victim in err[0]
    partial = tmp_path / "lytro" / ".2067.partial"
    assert not (partial / victim).exists() and not (partial / f"{victim}.part").exists()
    assert not (tmp_path / NAME).exists()
    mirror.corrupt.clear()
    assert main(["data", "fetch", NAME, "--dest", str(tmp_path), "--mirror", mirror.url, "--quiet"]) == 0
    _check_complete(tmp_path / NAME)


def test_the_catalogue_matches_the_shared_copy():
    """Every catalogued file is in ../shared/data/real/ with that size and checksum (SHA256SUMS)."""
    sums = dict(reversed(line.split(None, 1)) for line in (REAL / "SHA256SUMS").read_text().splitlines())
    for name, entry in catalogue()["datasets"].items():
        for f in entry["files"]:
            rel = f"./{entry['path']}/{f['name']}"
            assert sums[rel] == f["sha256"] and (REAL / rel).stat().st_size == f["bytes"], (name, f["name"])
        assert entry["url"].startswith("https://raw.githubusercontent.com/") and len(entry["url"].split("/")[5]) == 40
    json.dumps(catalogue())
