"""Where independent jobs run: in this process, in local worker processes, or on a Ray cluster.

Every executor runs a module-level function ``fn(task) -> dict`` on each task and yields
``(index, result)`` as the jobs finish, in any order. The function catches its own errors and
reports them in its result; a job the executor itself lost (a worker process killed twice, a Ray
task that failed after its retries) is yielded as ``{"error": ...}``. Whichever executor runs them,
the jobs compute the same results: they take their seeds from their task, never from the
process they run in.

Ray (``pip install vinespray[ray]``) is imported only when a Ray executor runs.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import socket
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol, TypeVar

from vinespray.errors import VinesprayError, one_line

log = logging.getLogger(__name__)

T = TypeVar("T")
Job = Callable[[T], dict[str, Any]]

#: one BLAS thread per worker (as the CLI sets for itself): small matrices, and as many
#: workers as cores
_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: modules a local worker process imports before its first job (forkserver preload)
_PRELOAD = ["vinespray.mission.run_pass", "vinespray.sim.loop", "vinespray.report.run_report"]


class ExecutorError(VinesprayError):
    """An executor cannot start (Ray missing, no cluster at the address, bad worker count)."""


class Executor(Protocol):
    """Runs jobs; :attr:`description` names it in reports (e.g. ``"2 local processes"``)."""

    description: str

    def run(self, fn: Job[T], tasks: Sequence[T]) -> Iterator[tuple[int, dict[str, Any]]]: ...


class SerialExecutor:
    """Every job in this process, one after the other, in order, on one BLAS thread like a
    worker process (a matrix product summed by two threads can differ in its last bits).

    The BLAS threads are limited with ``threadpoolctl`` when it is installed; without it, run
    with ``OPENBLAS_NUM_THREADS=1`` (the ``vinespray`` command sets it before numpy loads).
    """

    description = "this process"

    def run(self, fn: Job[T], tasks: Sequence[T]) -> Iterator[tuple[int, dict[str, Any]]]:
        with _one_blas_thread():
            for i, task in enumerate(tasks):
                yield i, fn(task)


def _one_blas_thread() -> contextlib.AbstractContextManager[object]:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


class ProcessExecutor:
    """Jobs in ``workers`` local processes (``concurrent.futures`` with a forkserver, or spawn
    where there is none: never fork, which would copy a MuJoCo or BLAS state in use).

    A worker that dies (killed, out of memory) breaks the pool and every job it held; those jobs
    run again once on a fresh pool (``max_retries``, as Ray retries a task on a lost node).
    """

    def __init__(self, workers: int | None = None, *, max_retries: int = 1) -> None:
        n = (os.cpu_count() or 1) if workers is None else workers
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ExecutorError(f"workers = {workers!r}: expected an integer >= 1")
        self.workers = n
        self.max_retries = max_retries
        self.description = self._describe(n)

    @staticmethod
    def _describe(n: int) -> str:
        return f"{n} local worker process{'es' if n > 1 else ''}"

    def run(self, fn: Job[T], tasks: Sequence[T]) -> Iterator[tuple[int, dict[str, Any]]]:
        todo = list(range(len(tasks)))
        # what ran, not what was allowed: --workers 100000 on 3 passes starts 3 processes
        self.description = self._describe(max(1, min(self.workers, len(tasks))))
        for attempt in range(self.max_retries + 1):
            if not todo:
                return
            lost: list[int] = []
            for i, result in self._run_pool(fn, tasks, todo):
                if result is None:  # the pool broke under this job
                    lost.append(i)
                else:
                    yield i, result
            if lost and attempt < self.max_retries:
                log.warning("a worker process died; running %d job(s) again", len(lost))
            todo = lost
        for i in todo:
            yield i, {"error": "worker lost: a worker process died while running this pass"}

    def _run_pool(
        self, fn: Job[T], tasks: Sequence[T], todo: list[int]
    ) -> Iterator[tuple[int, dict[str, Any] | None]]:
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload(_PRELOAD)
        for var in _THREAD_VARS:
            os.environ.setdefault(var, "1")  # the workers inherit the environment
        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(todo)), mp_context=ctx, initializer=_worker_init
        )
        finished = False
        try:
            futures: dict[Future[dict[str, Any]], int] = {
                pool.submit(fn, tasks[i]): i for i in todo
            }
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=futures.__getitem__):
                    try:
                        result: dict[str, Any] | None = fut.result()
                    except BrokenProcessPool:
                        result = None
                    except Exception as exc:  # e.g. a result that cannot be sent back
                        result = {"error": f"worker failed: {one_line(exc)}"}
                    yield futures[fut], result
            finished = True
        finally:
            if not finished:  # interrupted (Ctrl-C) or abandoned: stop the running jobs too
                _terminate_workers(pool)
            pool.shutdown(wait=True, cancel_futures=True)


def _worker_init() -> None:
    """Workers leave Ctrl-C to the parent, which stops them (no traceback from each)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for proc in list(getattr(pool, "_processes", {}).values()):  # earlier: the same by hand
        proc.terminate()


class RayExecutor:
    """Jobs as Ray tasks (one CPU each, retried on a lost node): on the cluster at ``address``
    (``"auto"``: the one this machine belongs to), on a local cluster started for the run
    (``"local"``), or on the Ray session already initialised in this process."""

    def __init__(self, address: str = "auto", *, max_retries: int = 3) -> None:
        self.address = address
        self.max_retries = max_retries
        self.description = f"Ray ({address})"

    def run(self, fn: Job[T], tasks: Sequence[T]) -> Iterator[tuple[int, dict[str, Any]]]:
        ray = import_ray()
        started = False
        if not ray.is_initialized():
            for var in _THREAD_VARS:  # a local cluster's workers inherit the environment
                os.environ.setdefault(var, "1")
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if self.address != "local":
                kwargs["address"] = self.address
            try:
                ray.init(**kwargs)
            except Exception as exc:  # ConnectionError, ValueError, RuntimeError ...
                raise ExecutorError(f"--ray {self.address}: {one_line(exc)}") from None
            started = True
        try:
            remote = ray.remote(num_cpus=1, max_retries=self.max_retries)(fn)
            refs = {remote.remote(task): i for i, task in enumerate(tasks)}
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    i = refs.pop(ref)
                    try:
                        result = ray.get(ref)
                    except Exception as exc:  # the task failed after its retries
                        result = {"error": f"Ray task lost: {one_line(exc)}"}
                    yield i, result
        finally:
            if started:
                ray.shutdown()


#: [s] how long a Ray head's port may take to answer before ``--ray HOST:PORT`` gives up
RAY_CONNECT_TIMEOUT_S = 5.0


def check_ray_address(address: str) -> None:
    """Raise :class:`ExecutorError` unless ``address`` is ``auto``, ``local`` or a
    ``[ray://]host:port`` that accepts a connection within :data:`RAY_CONNECT_TIMEOUT_S`: Ray
    itself waits minutes for an address that does not answer, printing its own log lines."""
    if address in ("auto", "local"):
        return
    where = address.removeprefix("ray://")
    host, _, port_text = where.rpartition(":")
    host = host.strip("[]")
    if not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ExecutorError(
            f"--ray {address}: expected 'auto', 'local' or an address host:port (ray://host:port)"
        )
    try:
        with socket.create_connection((host, int(port_text)), timeout=RAY_CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        reason = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ExecutorError(
            f"--ray {address}: cannot reach {host}:{port_text} ({reason}); is a Ray cluster's "
            "head running there?"
        ) from None


def import_ray() -> Any:
    """The ``ray`` module, or an :class:`ExecutorError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ExecutorError(
            "--ray needs Ray, which is not installed: pip install 'vinespray[ray]'"
        ) from None
    return ray


def make_executor(*, workers: int | None = None, ray: str | None = None) -> Executor:
    """The executor the CLI options ask for: Ray at ``ray`` when given, else local workers
    (``workers``; default the number of cores; 1: this process, no pool)."""
    if ray is not None:
        import_ray()
        check_ray_address(ray)
        return RayExecutor(ray)
    if workers == 1:
        return SerialExecutor()
    return ProcessExecutor(workers)
