"""The `lift` command. Each subcommand lives in its own module `cmd_<name>.py` here, exposing
`register(subparsers)`; modules are discovered automatically, so stages add commands without
editing a shared file."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from ..errors import LiftDataError


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(prog="lift", description="lift_nb: light-field 6DoF object tracking workbench")
    parser.add_argument("--version", action="version", version=f"lift_nb {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if mod.name.startswith("cmd_"):
            importlib.import_module(f"{__name__}.{mod.name}").register(sub)
    return parser


_SIGINT = {"seen": False}


def _on_sigint(signum, frame):
    _SIGINT["seen"] = True  # a Ctrl-C that lands inside a C extension's import surfaces as ImportError
    raise KeyboardInterrupt


def _note_sigint(signum, frame):
    _SIGINT["seen"] = True


def _build_parser_uninterrupted() -> argparse.ArgumentParser | None:
    """build_parser with Ctrl-C held back: it imports every command (about a second), and an import
    torn by KeyboardInterrupt leaves half-initialised extension modules behind. None when Ctrl-C came;
    from then on Ctrl-C raises KeyboardInterrupt (noted, for the ImportError case)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return build_parser()  # embedded (tests, a notebook): leave the host's handler alone
    signal.signal(signal.SIGINT, _note_sigint)
    try:
        parser = build_parser()
    finally:
        signal.signal(signal.SIGINT, _on_sigint)
    return None if _SIGINT["seen"] else parser


def main(argv: list[str] | None = None) -> int:
    parser = _build_parser_uninterrupted()
    if parser is None:
        print("lift: interrupted while starting; nothing was run", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except LiftDataError as exc:
        print(f"lift {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C: one line, never a traceback (a run resumes where it stopped)
        where = f" {exc}" if str(exc) else ""
        print(f"lift {args.command}: interrupted{where}; rerun the same command to resume", file=sys.stderr)
        return 130
    except ImportError:
        if not _SIGINT["seen"]:
            raise
        print(f"lift {args.command}: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except MemoryError as exc:
        print(f"lift {args.command}: error: out of memory{f' ({exc})' if str(exc) else ''}: ask for less "
              "(fewer or smaller views, fewer frames)", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the readers did not wrap: still one line with the path, never a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"lift {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
