"""File access that fails in one line: every OSError or decode error on an input or output becomes a
LiftDataError naming the path and what is wrong (the CLI prints it and exits 2), and every result
file is written atomically (a temporary file in the same folder, then os.replace)."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from ..errors import LiftDataError


def os_problem(exc: OSError) -> str:
    """The reason of an OSError in words ("Permission denied", "Is a directory", ...)."""
    return exc.strerror or type(exc).__name__


def link_problem(path: str | Path) -> str | None:
    """What is wrong with `path` when it is a symbolic link that leads nowhere (a loop, or a missing
    target), else None: such a path is neither a file nor a folder, and saying so would mislead."""
    path = Path(path)
    if not path.is_symlink():
        return None
    try:
        path.stat()
    except OSError as exc:
        import errno

        if exc.errno == errno.ELOOP:
            return "is a symbolic link that loops (it leads back to itself)"
        return f"is a broken symbolic link (its target {os.readlink(path)!r} does not exist)"
    return None


def read_bytes(path: str | Path, what: str = "file") -> bytes:
    """The bytes of a file; LiftDataError (naming the path) when it is missing, a folder or unreadable."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise LiftDataError(f"{what} is missing", path) from None
    except IsADirectoryError:
        raise LiftDataError(f"{what} is a folder, expected a file", path) from None
    except OSError as exc:
        raise LiftDataError(f"cannot read {what} ({os_problem(exc)})", path) from None


def read_text(path: str | Path, what: str = "file") -> str:
    """A UTF-8 text file's content (a BOM is dropped); LiftDataError for other encodings."""
    path = Path(path)
    data = read_bytes(path, what)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LiftDataError(f"{what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                            "save it as UTF-8", path) from None


def list_dir(folder: str | Path, what: str = "folder") -> list[Path]:
    """The entries of a folder, sorted by name; LiftDataError when it is missing or unreadable."""
    folder = Path(folder)
    try:
        return sorted(folder.iterdir())
    except FileNotFoundError:
        raise LiftDataError(f"{what} is missing", folder) from None
    except NotADirectoryError:
        raise LiftDataError(f"{what} is a file, expected a folder", folder) from None
    except OSError as exc:
        raise LiftDataError(f"cannot list {what} ({os_problem(exc)})", folder) from None


@contextmanager
def atomic_path(path: str | Path, what: str = "file") -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path` in one step (os.replace), on
    failure it is removed, so a reader never sees half a file and nothing `*.tmp` is left behind. An
    OSError while writing becomes a LiftDataError naming `path`."""
    path = Path(path)
    if path.is_dir():
        raise LiftDataError(f"is a folder; cannot write the {what} there (give a file name)", path)
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise LiftDataError(f"cannot write the {what}: it lies under {parent}, which is a file, not a folder",
                                    path)
            break
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LiftDataError(f"cannot create the folder for the {what} ({os_problem(exc)})", path.parent) from None
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise LiftDataError(f"cannot write the {what} ({os_problem(exc)})", path) from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _unlink_quietly(p: Path) -> None:
    try:
        p.unlink()
    except OSError:
        pass
