"""`lift bench SUITE_DIR --methods a,b --out reports/bench/ [--depth-source sensor|gt] [--engine dask ...]`.

Every (sequence, method) run is a task: in this process by default, or on Dask (`--engine dask`: a
LocalCluster of one single-threaded worker per core; `--workers N`; `--scheduler ADDRESS` joins a
running cluster; `--slurm-jobs N` starts Slurm jobs through dask-jobqueue). Same run folders and
results either way; finished runs are reused; a failed run is listed and the others go on (exit 1).
"""

from __future__ import annotations

import sys


def add_engine_arguments(p) -> None:
    """--engine, --workers, --scheduler, --slurm-jobs, --threads-per-task (lift bench, lift sweep)."""
    g = p.add_argument_group("engine", "where the tasks run (lift_nb.harness.engine; why Dask: environment.md)")
    g.add_argument("--engine", choices=["serial", "dask"], default=None,
                   help="serial: one task after the other in this process (default); dask: on a Dask cluster "
                        "(implied by --workers, --scheduler, --slurm-jobs)")
    g.add_argument("--workers", type=int, default=None,
                   help="worker processes of the LocalCluster (default: the usable cores)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="join a running Dask cluster: tcp://HOST:8786 or a scheduler JSON file "
                        "(its workers need lift_nb and the data paths; start them with --nthreads 1)")
    g.add_argument("--slurm-jobs", type=int, default=None, metavar="N",
                   help="start N Slurm jobs of one worker each (dask-jobqueue; queue, account, walltime, memory "
                        "from dask's jobqueue.slurm configuration)")
    g.add_argument("--threads-per-task", type=int, default=None, metavar="N",
                   help="torch/numba/Open3D/OMP threads of each task (default: 1 on dask, all in serial)")


def engine_from_args(args):
    from ..harness.engine import Engine

    kind = args.engine or ("dask" if (args.workers or args.scheduler or args.slurm_jobs) else "serial")
    return Engine(kind, workers=args.workers, scheduler=args.scheduler, slurm_jobs=args.slurm_jobs,
                  threads=args.threads_per_task)


def run(args) -> int:
    from ..errors import LiftDataError
    from ..harness import default_method
    from ..harness.bench import BenchFailed, run_bench
    from .cmd_track import bench_options
    from ..progress import TqdmProgress

    methods = [m.strip() for m in (args.methods or default_method()).split(",") if m.strip()]
    if not methods:
        raise LiftDataError("--methods is empty")
    seqs = [s.strip() for s in args.only.split(",")] if args.only else None
    engine = engine_from_args(args)
    runs = TqdmProgress("bench", quiet=args.quiet)  # one line per run comes through log

    track_progress = None
    if engine.kind == "serial":
        def track_progress(seq, method):
            return TqdmProgress(f"  {method} {seq}", quiet=args.quiet, leave=False)

    failed = None
    try:
        res = run_bench(args.suite, methods, args.out, depth_source=args.depth_source, sequences=seqs,
                        options=bench_options(methods, args), max_frames=args.max_frames,
                        log=runs.write, progress=runs,
                        track_progress=track_progress, engine=engine, tables_only=args.tables_only,
                        noise_seeds=args.noise_seeds)
    except BenchFailed as exc:
        res, failed = exc.result, exc
    finally:
        runs.close()
    print(res.markdown)
    print(f"wrote {res.md_path} and {res.csv_path}")
    if failed is not None:
        print(f"lift bench: {failed}", file=sys.stderr)
        return 1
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
    p.add_argument("--noise-seeds", type=int, default=0, metavar="M",
                   help="track every sequence M times, perturbed by noise seeds 1..M as a real rig would record "
                        "it (lift track --noise-seed); tables show mean ± std over the seeds (default 0: as stored)")
    p.add_argument("--tables-only", action="store_true",
                   help="compute nothing: tabulate the finished runs, list the unfinished ones as left out")
    add_set_argument(p)
    add_quiet_argument(p)
    add_method_arguments(p)
    add_engine_arguments(p)
    p.set_defaults(func=run)
