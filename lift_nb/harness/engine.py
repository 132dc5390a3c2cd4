"""Independent tasks (a `lift bench` run, a `lift sweep` notebook point) run in this process or on
a Dask distributed cluster; the outcome is the same either way.

    Engine()                                  # serial: in this process, one task after the other
    Engine("dask")                            # a LocalCluster: one single-threaded worker process per core
    Engine("dask", workers=4)                 # ... of 4 workers
    Engine("dask", scheduler="tcp://host:8786")   # join a running cluster (or a scheduler JSON file)
    Engine("dask", slurm_jobs=8)              # dask-jobqueue: 8 Slurm jobs of one worker each

`run_tasks(tasks, engine, on_done)` runs every Task and gives one Outcome per task, in task order.
A task that raises is an Outcome with ok=False, its error and traceback: the others go on. So is
a task whose worker died (the scheduler retries it on another worker first, its
`distributed.scheduler.allowed-failures` times). Why Dask and not Ray: environment.md.

Threads: on the engine every task runs with `threads` threads (default 1) in torch, Open3D and
the render pool (numba kernels), and OMP/MKL/OpenBLAS/NUMBA/LIFT_RENDER_THREADS say the same to the libraries
and subprocesses (notebook kernels) started after it, so N workers on N cores do not oversubscribe
them; a LocalCluster's (and Slurm job's) worker processes get those variables before they start.
A worker runs one task at a time (a process-wide lock: the thread limits are per process); give an
existing cluster's workers `--nthreads 1` to use all of them.

Each task must be process-safe on its own: lift bench runs each write their own run folder under
the run lock of lift_nb.io.results, so a task retried or rerun resumes where it stopped.
"""

from __future__ import annotations

import contextlib
import os
import socket
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import LiftDataError

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS",
               "LIFT_RENDER_THREADS")
KINDS = ("serial", "dask")


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Engine:
    """Where tasks run (see the module docstring). threads: per task; default 1 on dask, and left
    as it is (every core) in serial."""

    kind: str = "serial"
    workers: int | None = None
    scheduler: str | None = None
    slurm_jobs: int | None = None
    threads: int | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise LiftDataError(f"engine must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.kind == "serial" and (self.workers or self.scheduler or self.slurm_jobs):
            raise LiftDataError("workers, a scheduler address and Slurm jobs need the dask engine")
        if self.scheduler and self.slurm_jobs:
            raise LiftDataError("give a scheduler address or Slurm jobs, not both")
        for name in ("workers", "slurm_jobs", "threads"):
            v = getattr(self, name)
            if v is not None and int(v) < 1:
                raise LiftDataError(f"{name} must be >= 1, got {v}")

    @property
    def task_threads(self) -> int | None:
        return self.threads if self.threads is not None else (1 if self.kind == "dask" else None)

    def describe(self) -> str:
        if self.kind == "serial":
            return "serial (this process)"
        if self.scheduler:
            where = f"the Dask cluster at {self.scheduler}"
        elif self.slurm_jobs:
            where = f"{self.slurm_jobs} Slurm job(s) (dask-jobqueue)"
        else:
            where = f"a Dask LocalCluster of {self.workers or usable_cores()} worker process(es)"
        return f"{where}, {self.task_threads} thread(s) per task"


@dataclass
class Task:
    """key: unique name (shown in logs and on the dashboard); fn(*args, **kwargs) is what runs; fn
    must be importable by the workers (a module-level function of an installed package)."""

    key: str
    fn: Callable
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)


@dataclass
class Outcome:
    """What became of one task: its return value, or the error (one line) and traceback."""

    key: str
    ok: bool
    value: Any = None
    error: str | None = None
    traceback: str | None = None
    seconds: float = 0.0
    where: str = ""  # host:pid that ran it


_TASK_LOCK = threading.Lock()  # one task at a time per process (thread limits are process-wide)


def _nothing() -> None:
    pass


def limit_threads(n: int | None) -> Callable[[], None]:
    """Use n threads in torch, Open3D and lift_nb's render pool (its numba kernels run on that pool;
    lift_nb has no numba parallel=True kernel), and tell the libraries and subprocesses started
    later through THREAD_VARS (None: change nothing). Returns a function that puts the previous
    settings back."""
    if n is None:
        return _nothing
    n = max(1, int(n))
    env = {var: os.environ.get(var) for var in THREAD_VARS}
    for var in THREAD_VARS:
        os.environ[var] = str(n)
    import open3d as o3d
    import torch

    from ..render import raster_cpu

    before = (torch.get_num_threads(), raster_cpu._NUM_THREADS, o3d.utility.get_max_threads())
    if before[0] != n:
        torch.set_num_threads(n)
    raster_cpu.set_num_threads(n)
    o3d.utility.set_max_threads(n)

    def restore() -> None:
        for var, value in env.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
        if torch.get_num_threads() != before[0]:
            torch.set_num_threads(before[0])
        raster_cpu.set_num_threads(before[1])
        o3d.utility.set_max_threads(before[2])

    return restore


def call(fn: Callable, args: tuple, kwargs: dict, threads: int | None, key: str, keep_threads: bool = False) -> Outcome:
    """Run one task here and catch what it raises (this is what a worker executes). The thread limits
    are undone afterwards unless keep_threads (a worker keeps them: its next task wants the same)."""
    with _TASK_LOCK:
        t0 = time.perf_counter()
        where = f"{socket.gethostname()}:{os.getpid()}"
        restore = _nothing
        try:
            restore = limit_threads(threads)
            value = fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - reported in the summary; the other tasks go on
            return Outcome(key, False, None, f"{type(exc).__name__}: {exc}", traceback.format_exc(),
                           time.perf_counter() - t0, where)
        finally:
            if not keep_threads:
                restore()
        return Outcome(key, True, value, None, None, time.perf_counter() - t0, where)


def run_tasks(tasks: list[Task], engine: Engine | None = None, on_done: Callable | None = None,
              log: Callable | None = None) -> list[Outcome]:
    """Run every task on the engine; one Outcome per task, in task order. on_done(outcome) is called
    as each finishes (in completion order); log(str) gets a line about the engine."""
    engine = engine or Engine()
    done = on_done or (lambda o: None)
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise LiftDataError("task keys must be unique")
    if engine.kind == "serial" or not tasks:
        out = []
        for t in tasks:
            out.append(call(t.fn, t.args, t.kwargs, engine.task_threads, t.key))
            done(out[-1])
        return out
    return _run_dask(tasks, engine, done, log or (lambda s: None))


def _run_dask(tasks: list[Task], engine: Engine, done: Callable, say: Callable) -> list[Outcome]:
    from distributed import as_completed

    results: dict[int, Outcome] = {}
    with open_client(engine, say) as client:
        token = uuid.uuid4().hex[:8]
        futures = [client.submit(call, t.fn, t.args, t.kwargs, engine.task_threads, t.key, True,
                                 key=f"lift-{t.key}-{token}", pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - the worker died (KilledWorker after retries), cancelled, ...
                res = Outcome(tasks[i].key, False, None, f"{type(exc).__name__}: {exc}", traceback.format_exc())
            results[i] = res
            done(res)
    return [results[i] for i in range(len(tasks))]


class open_client:
    """Context manager: a distributed.Client on the engine's cluster (started, or joined), closed after."""

    def __init__(self, engine: Engine, say: Callable | None = None):
        self.engine, self.say = engine, say or (lambda s: None)
        self.cluster = self.client = None

    def __enter__(self):
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - it is a dependency
            raise LiftDataError(f"the dask engine needs dask and distributed ({exc}); pip install -r requirements.txt"
                                ) from None

        e = self.engine
        try:
            if e.scheduler:
                target = e.scheduler
                if Path(target).is_file():  # a scheduler file (dask scheduler --scheduler-file)
                    self.client = Client(scheduler_file=target, timeout="30s")
                else:
                    self.client = Client(target, timeout="30s")
            else:
                import dask

                # Coarse tasks: hand a worker a task only when it has a free thread (the default 1.1
                # queues a second one on it, which then waits behind a long run). And glibc's own
                # malloc thresholds: the nanny's MALLOC_TRIM_THRESHOLD_=65536 turns off the dynamic
                # mmap threshold, so every large temporary array is mmap'ed and faulted in afresh
                # (measured: 25x the page faults, +10 % CPU on a lift run).
                # The workers' statistical profiler (a thread sampling every stack 100 times a second)
                # is off: a task is one long call, the profile says nothing about it.
                with dask.config.set({"distributed.scheduler.worker-saturation": 1.0,
                                      "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                                      "distributed.worker.profile.enabled": False}):
                    self.cluster = slurm_cluster(e) if e.slurm_jobs else local_cluster(e)
                if e.slurm_jobs:
                    self.cluster.scale(jobs=e.slurm_jobs)
                self.client = Client(self.cluster)
        except (OSError, TimeoutError) as exc:
            self.__exit__(None, None, None)
            where = e.scheduler or ("the Slurm cluster" if e.slurm_jobs else "a LocalCluster")
            raise LiftDataError(f"cannot reach the Dask scheduler of {where} ({type(exc).__name__}: {exc})") from None
        workers = self.client.scheduler_info().get("workers", {})
        multi = [w for w in workers.values() if int(w.get("nthreads", 1)) > 1]
        self.say(f"[engine] {e.describe()}; {len(workers)} worker(s) now"
                 + (f"; {len(multi)} have several threads: they run one task at a time (start them with "
                    "--nthreads 1)" if multi else ""))
        return self.client

    def __exit__(self, *exc):
        for obj in (self.client, self.cluster):
            if obj is not None:
                with contextlib.suppress(Exception):  # closing a cluster that is already gone
                    obj.close()
        return False


def _thread_env(engine: Engine) -> dict:
    n = engine.task_threads or 1
    return {var: str(n) for var in THREAD_VARS}


def worker_environment(threads: int = 1) -> dict[str, str]:
    """The environment a `dask worker` of ours starts with (a Slurm job exports it; the loopback
    cluster sets it; export it yourself before `dask worker` on your machines, README "On a
    cluster"): the thread variables at `threads`; glibc's own malloc thresholds at their ceiling,
    which an exported value makes win over the nanny's MALLOC_TRIM_THRESHOLD_=65536 (that value
    turns off the dynamic mmap threshold: measured 25x the page faults, +10 % CPU on a lift run);
    and the workers' statistical profiler off (a task is one long call). reports/engine.md measures
    workers started with it against workers started with Dask's defaults, on the same runs."""
    return {**{var: str(threads) for var in THREAD_VARS}, "MALLOC_TRIM_THRESHOLD_": str(64 << 20),
            "MALLOC_MMAP_THRESHOLD_": str(32 << 20), "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}


def local_cluster(engine: Engine):
    """A LocalCluster of single-threaded worker processes (no dashboard: no port to clash on a shared machine)."""
    import logging

    from distributed import LocalCluster

    return LocalCluster(n_workers=engine.workers or usable_cores(), threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=logging.ERROR, env=_thread_env(engine))


def slurm_cluster(engine: Engine):
    """A dask-jobqueue SLURMCluster (not scaled yet): one worker process per job, with the
    thread variables exported in the job script. Queue, account, walltime, memory and the like come
    from dask's configuration (jobqueue.slurm in ~/.config/dask/jobqueue.yaml or DASK_JOBQUEUE__SLURM__*);
    cores default to the threads per task, memory to 8 GiB."""
    import dask
    from dask_jobqueue import SLURMCluster

    cfg = dask.config.get("jobqueue.slurm", default={}) or {}
    kw: dict = {"processes": 1}
    if not cfg.get("cores"):
        kw["cores"] = engine.task_threads or 1
    if not cfg.get("memory"):
        kw["memory"] = "8GiB"
    prologue = list(cfg.get("job-script-prologue") or [])
    env = worker_environment(engine.task_threads or 1)
    kw["job_script_prologue"] = prologue + [f"export {k}={v}" for k, v in env.items()]
    return SLURMCluster(**kw)
