"""`lift reports [--smoke]`: execute every notebook with papermill and index the figures."""

from __future__ import annotations

from pathlib import Path


def run(args) -> int:
    from ..notebook_sources import find_notebooks
    from ..reports import run_reports
    from .progress import bar, say

    only = args.only or None
    n = len(find_notebooks(only=only))
    notebooks = bar(n, "reports", unit="notebook", quiet=args.quiet)

    def log(line: str) -> None:  # each line flushed as it happens (a log file shows "running" before "ok")
        say(line, notebooks)
        if notebooks is not None and "] ok in " in line:
            notebooks.update(1)

    try:
        runs = run_reports(smoke=args.smoke, out=Path(args.out) if args.out else None, only=only, log=log)
    finally:
        if notebooks is not None:
            notebooks.close()
    failed = [r for r in runs if not r.ok]
    print(f"{sum(r.ok for r in runs)} notebook(s) ok, {len(failed)} failed; "
          f"{sum(r.seconds for r in runs) / 60:.1f} min")
    return 1 if failed else 0


def register(sub) -> None:
    p = sub.add_parser("reports", help="regenerate figures and tables by running the notebooks headless")
    p.add_argument("--smoke", action="store_true", help="tiny data, into reports/_smoke/ (what CI runs)")
    p.add_argument("--out", default=None, help="output folder (default reports/ or reports/_smoke/)")
    p.add_argument("--only", nargs="*", help="notebook name prefixes to run, e.g. 00 03")
    from .progress import add_quiet_argument

    add_quiet_argument(p)
    p.set_defaults(func=run)
