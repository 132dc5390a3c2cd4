"""`lift worker SCHEDULER`: a `dask worker` for `lift bench --scheduler` / `lift sweep --scheduler`,
started with the environment our runs want (lift_nb.harness.engine.worker_environment: one thread
per library per task, glibc's malloc thresholds instead of the nanny's, no statistical profiler).

    dask scheduler --scheduler-file ~/dask.json &
    lift worker ~/dask.json --nworkers 8 &        # on each machine
    lift bench data/synthetic --methods lift,icp --scheduler ~/dask.json

It replaces itself with `python -m dask worker ...` (Ctrl-C and signals reach Dask directly);
arguments after `--` go to `dask worker` as they are.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def worker_command(scheduler: str, nworkers: int = 1, threads: int = 1, extra=()) -> tuple[list[str], dict]:
    """(argv, environment) of the `dask worker` that `lift worker` becomes: one thread per worker
    process (a task uses `threads` threads inside it), the scheduler as an address or a file."""
    from ..errors import LiftDataError
    from ..harness.engine import worker_environment

    if nworkers < 1 or threads < 1:
        raise LiftDataError(f"--nworkers and --threads-per-task must be >= 1, got {nworkers} and {threads}")
    if "://" in scheduler:
        target = [scheduler]
    else:
        path = Path(scheduler).expanduser()
        if not path.is_file():
            raise LiftDataError(f"{scheduler}: no such scheduler file (give tcp://HOST:PORT or the file that "
                                "`dask scheduler --scheduler-file` wrote)")
        target = ["--scheduler-file", str(path)]
    argv = [sys.executable, "-m", "dask", "worker", *target, "--nworkers", str(nworkers), "--nthreads", "1",
            *extra]
    return argv, {**os.environ, **worker_environment(threads)}


def run(args) -> int:
    argv, env = worker_command(args.scheduler, args.nworkers, args.threads_per_task, args.dask_args)
    print("lift worker: " + " ".join(argv[2:]), flush=True)
    os.execvpe(argv[0], argv, env)
    return 0  # pragma: no cover - exec does not return


def register(sub) -> None:
    p = sub.add_parser("worker", help="start a dask worker for `lift bench --scheduler` (our worker environment)")
    p.add_argument("scheduler", help="tcp://HOST:PORT, or the scheduler file of `dask scheduler --scheduler-file`")
    p.add_argument("--nworkers", type=int, default=1, help="worker processes on this machine (default 1)")
    p.add_argument("--threads-per-task", type=int, default=1,
                   help="threads a task may use inside its worker (torch, Open3D, the render pool; default 1)")
    p.add_argument("dask_args", nargs="*", metavar="-- DASK_WORKER_ARGS",
                   help="passed to `dask worker` as they are (after --)")
    p.set_defaults(func=run)
