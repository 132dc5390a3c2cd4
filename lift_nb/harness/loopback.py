"""A real Dask cluster on this machine's loopback address: one `dask scheduler` and N `dask worker`
processes, started from the command line exactly as on a cluster of machines (README, "Sweeps on an
engine"), so `lift bench --scheduler FILE` can be tried and tested without a second machine.

    with loopback_cluster(2, tmp / "cluster") as c:
        subprocess.run(["lift", "bench", suite, "--scheduler", c.scheduler_file, ...])

Each worker is its own process (`--nworkers 1 --nthreads 1`) started with
`engine.worker_environment(1)` (one thread per library, glibc's malloc thresholds, no profiler), as
the Slurm job script and the README's commands do; `dask_defaults=True` starts them with Dask's own
defaults instead (what benchmarks/engine.py compares). The context manager waits until every worker has joined and stops
all processes on exit (workers first), also when the body raises.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ..errors import LiftDataError
from .engine import THREAD_VARS, worker_environment


@dataclass
class LoopbackCluster:
    """scheduler_file: the JSON the scheduler wrote (give it to --scheduler); address: tcp://127.0.0.1:PORT;
    worker_pids: the worker processes' pids (the processes that run tasks)."""

    scheduler_file: Path
    address: str
    worker_pids: list[int]


def _dask(*args: str) -> list[str]:
    return [sys.executable, "-m", "dask", *args]


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@contextmanager
def loopback_cluster(n_workers: int, folder: str | os.PathLike, *, env: dict | None = None,
                     timeout: float = 120.0, dask_defaults: bool = False):
    """Start `dask scheduler` on 127.0.0.1 (a free port, no dashboard) and n_workers `dask worker`
    processes; yield a LoopbackCluster once all have joined; stop them on exit.

    Args:
        n_workers: worker processes, one thread each.
        folder: where the scheduler file and the processes' logs go (created).
        env: the processes' environment (default os.environ); PYTHONPATH in it decides which lift_nb
            the workers import.
        timeout: seconds to wait for the scheduler and the workers.
        dask_defaults: start the workers with only the thread variables at 1, not the rest of
            worker_environment (the nanny's malloc setting and the profiler as Dask ships them).
    """
    from distributed import Client

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sched_file = folder / "scheduler.json"
    sched_file.unlink(missing_ok=True)
    base = dict(os.environ if env is None else env)
    worker_env = {**base, **({v: "1" for v in THREAD_VARS} if dask_defaults else worker_environment(1))}
    procs: list[subprocess.Popen] = []
    logs = []
    try:
        log = open(folder / "scheduler.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen(
            _dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                  "--scheduler-file", str(sched_file)),
            stdout=log, stderr=subprocess.STDOUT, env=base, cwd=folder))
        deadline = time.monotonic() + timeout
        address = None
        while address is None:
            try:  # the scheduler writes its file in place: it may be there and still half written
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                if procs[0].poll() is not None or time.monotonic() > deadline:
                    raise LiftDataError(f"dask scheduler did not start; see {folder / 'scheduler.log'}") from None
                time.sleep(0.2)
        for i in range(n_workers):
            log = open(folder / f"worker{i}.log", "w")
            logs.append(log)
            procs.append(subprocess.Popen(
                _dask("worker", "--scheduler-file", str(sched_file), "--nworkers", "1", "--nthreads", "1",
                      "--name", f"loopback-{i}", "--no-dashboard", "--local-directory", str(folder / f"w{i}")),
                stdout=log, stderr=subprocess.STDOUT, env=worker_env, cwd=folder))
        with Client(address, timeout="30s") as client:
            while (joined := len(client.scheduler_info(n_workers=-1).get("workers", {}))) < n_workers:
                if any(p.poll() is not None for p in procs) or time.monotonic() > deadline:
                    raise LiftDataError(f"{joined} of {n_workers} dask workers joined; see {folder}/worker*.log")
                time.sleep(0.2)
            pids = sorted(client.run(os.getpid).values())
        yield LoopbackCluster(sched_file, address, pids)
    finally:
        _stop(procs[1:])
        _stop(procs[:1])
        for log in logs:
            log.close()
