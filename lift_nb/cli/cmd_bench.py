"""`lift bench SUITE_DIR --methods a,b --out reports/bench/ [--depth-source sensor|gt]`."""

from __future__ import annotations


def run(args) -> int:
    from ..errors import LiftDataError
    from ..harness import default_method
    from ..harness.bench import run_bench
    from .cmd_track import bench_options

    methods = [m.strip() for m in (args.methods or default_method()).split(",") if m.strip()]
    if not methods:
        raise LiftDataError("--methods is empty")
    seqs = [s.strip() for s in args.only.split(",")] if args.only else None
    from ..harness.bench import find_sequences
    from .progress import FrameLog, bar, say

    n_seq = len(seqs) if seqs else len(find_sequences(args.suite))
    runs = bar(n_seq * len(methods), "bench", unit="run", quiet=args.quiet)

    def line(s: str) -> None:
        say(s, runs)
        if runs is not None and s.startswith("[bench]"):
            runs.update(1)

    try:
        res = run_bench(args.suite, methods, args.out, depth_source=args.depth_source, sequences=seqs,
                        options=bench_options(methods, args), max_frames=args.max_frames, log=line,
                        track_log=lambda seq, method: FrameLog(f"  {method} {seq}", quiet=args.quiet, leave=False))
    finally:
        if runs is not None:
            runs.close()
    print(res.markdown)
    print(f"wrote {res.md_path} and {res.csv_path}")
    return 0


def register(sub) -> None:
    from .cmd_track import add_method_arguments, add_set_argument
    from .progress import add_quiet_argument

    p = sub.add_parser("bench", help="run methods on every sequence of a suite and tabulate the metrics")
    p.add_argument("suite", help="folder of LiFT sequences (e.g. data/synthetic)")
    p.add_argument("--methods", default=None, help="comma-separated method names (default: the default method)")
    p.add_argument("--out", default="reports/bench", help="results: OUT/runs/<depth>/<method>/<seq>/ and the tables")
    p.add_argument("--depth-source", default="sensor", choices=["sensor", "gt"])
    p.add_argument("--only", default=None, help="comma-separated subset of sequence names")
    p.add_argument("--max-frames", type=int, default=None, help="track only the first N frames of each sequence")
    add_set_argument(p)
    add_quiet_argument(p)
    add_method_arguments(p)
    p.set_defaults(func=run)
