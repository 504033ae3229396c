"""Run cases on a Dask cluster and hand each result to the coordinator as it arrives.

The coordinator (this process) submits a bounded *window* of futures, refills it as results
come back (``as_completed`` + ``add``) and writes every result into the store immediately
(:mod:`pipeline.store`). Writing from the coordinator rather than from the tasks is a
deliberate choice: there is a single writer, so no two processes ever touch the same chunk
or the store attributes; workers need no access to the store (a remote scheduler's workers
may not even see the coordinator's disk or fsspec credentials); and the results are small
(poses and curves, tens of kB). A kill of the coordinator loses only the cases in flight.

Failure handling, by cause:

- an exception inside a case (bad parameters, packer budget exhausted, no GPU) is caught on
  the worker by :func:`_guarded` and comes back as a failed result: it is deterministic, so
  retrying it would only waste time; it is stored and the next ``run`` retries it;
- a worker that dies (killed, out of memory, segfault) is replaced by its nanny and the
  scheduler reruns its tasks elsewhere; ``retries=`` covers the remaining scheduler-level
  errors, and a case that kills ``distributed.scheduler.allowed-failures`` workers in a
  row comes back as ``KilledWorker`` and is recorded as failed.

GPUs: a task asks for the abstract resource ``GPU=1`` only when the backend may use CuPy and
the cluster's workers advertise that resource (``dask worker --resources GPU=1``, or
``cluster: {kind: cuda}``); asking on a cluster without it would wait forever.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterable

from .backend import get_namespace
from .errors import PipelineError, StoreError
from .runlock import run_lock
from .study import ClusterSpec

__all__ = ["run_study", "run_cases", "connect", "ClusterError", "gpu_resources", "default_window",
           "local_size"]

JOBQUEUE = {"slurm": "SLURMCluster", "pbs": "PBSCluster", "sge": "SGECluster",
            "lsf": "LSFCluster", "htcondor": "HTCondorCluster", "oar": "OARCluster",
            "moab": "MoabCluster"}


class ClusterError(PipelineError):
    """A cluster cannot be started or reached (bad address, missing dask-jobqueue, ...)."""


def local_size(spec: ClusterSpec, workers: int | None = None) -> tuple[int, int]:
    """``(n_workers, threads_per_worker)`` of a LocalCluster.

    Worker *processes* of one thread each by default, one per core: the kernels hold the GIL
    in their Python loops (DEM), so processes, not threads, give parallelism. ``--workers N``
    spreads the cores over N workers.
    """
    cores = os.cpu_count() or 1
    n = workers or spec.n_workers or cores
    threads = spec.threads_per_worker or (max(1, cores // n) if (workers or spec.n_workers)
                                          else 1)
    return int(n), int(threads)


@contextlib.contextmanager
def connect(spec: ClusterSpec, *, scheduler: str | None = None, workers: int | None = None):
    """Start or join a cluster and yield ``(client, description)``.

    Parameters
    ----------
    spec : ClusterSpec
        The study's ``cluster:`` section.
    scheduler : str, optional
        Address of an existing scheduler (``--scheduler``); overrides ``spec``.
    workers : int, optional
        Worker count of a local cluster (``--workers``); overrides ``spec.n_workers``.

    Raises
    ------
    ClusterError
        The scheduler is unreachable, a required package is missing, or no worker came.
    """
    from distributed import Client, LocalCluster  # noqa: PLC0415

    address = scheduler or spec.address
    cluster = None
    timeout = spec.timeout
    try:
        if address:
            client = Client(address, timeout=timeout)
            desc = f"scheduler {address}"
        elif spec.scheduler_file:
            client = Client(scheduler_file=spec.scheduler_file, timeout=timeout)
            desc = f"scheduler file {spec.scheduler_file}"
        elif spec.kind in JOBQUEUE:
            try:
                import dask_jobqueue  # noqa: PLC0415
            except ImportError:
                raise ClusterError(f"cluster.kind = {spec.kind!r} needs dask-jobqueue: "
                                   "pip install dask-jobqueue") from None
            cluster = getattr(dask_jobqueue, JOBQUEUE[spec.kind])(**spec.options)
            cluster.scale(jobs=spec.jobs)
            client = Client(cluster, timeout=timeout)
            desc = f"{JOBQUEUE[spec.kind]} x {spec.jobs} jobs"
        elif spec.kind == "cuda":
            try:
                from dask_cuda import LocalCUDACluster  # noqa: PLC0415
            except ImportError:
                raise ClusterError("cluster.kind = 'cuda' needs dask-cuda: "
                                   "pip install dask-cuda") from None
            # one worker per GPU, each advertising GPU=1 so cupy tasks claim a whole device
            options = {"resources": {"GPU": 1}, "preload": ["pipeline._worker_setup"],
                       **spec.options}
            cluster = LocalCUDACluster(**options)
            client = Client(cluster, timeout=timeout)
            desc = "LocalCUDACluster"
        else:
            n, threads = local_size(spec, workers)
            kwargs = {"resources": dict(spec.resources)} if spec.resources else {}
            if spec.memory_limit:
                kwargs["memory_limit"] = spec.memory_limit
            # ":0": a free port for the scheduler's HTTP routes; the default 8787 clashes
            # (and warns on stderr) when two runs share a machine
            # silence_logs CRITICAL: at shutdown a worker's heartbeat can race the closing
            # scheduler and log a CommClosedError traceback at ERROR level (seen in CI),
            # which would break the one-line error output; task errors are reported by the
            # pipeline itself. `cluster: {options: {silence_logs: 20}}` brings logs back.
            # preload: the workers ignore a terminal's Ctrl-C (see _worker_setup)
            kwargs = {"silence_logs": logging.CRITICAL, "preload": ["pipeline._worker_setup"],
                      **kwargs, **spec.options}
            cluster = LocalCluster(n_workers=n, threads_per_worker=threads, processes=True,
                                   dashboard_address=":0", **kwargs)
            client = Client(cluster, timeout=timeout)
            desc = f"LocalCluster {n} workers x {threads} threads"
    except PipelineError:
        raise
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        if cluster is not None:
            cluster.close()
        where = address or spec.scheduler_file or spec.kind
        raise ClusterError(f"cannot start or reach the cluster ({where}): "
                           f"{' '.join(str(exc).split())}") from None
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise ClusterError(f"no worker joined the cluster ({desc}) within {timeout:g} s; "
                               "raise cluster.timeout or check the workers") from None
        yield client, desc
    finally:
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()


def gpu_resources(client, backend: str) -> dict | None:
    """``{"GPU": 1}`` when tasks should claim a GPU, else None.

    Only for ``backend`` ``cupy`` or ``auto`` *and* a cluster whose workers advertise a
    ``GPU`` resource; a resource no worker has would leave the task waiting forever.
    """
    if backend == "numpy":
        return None
    workers = client.scheduler_info(n_workers=-1).get("workers", {})
    if any(w.get("resources", {}).get("GPU", 0) >= 1 for w in workers.values()):
        return {"GPU": 1}
    return None


def default_window(client) -> int:
    """Futures in flight: twice the cluster's threads (keeps workers busy, memory bounded)."""
    workers = client.scheduler_info(n_workers=-1).get("workers", {})
    return max(2, 2 * sum(int(w.get("nthreads", 1)) for w in workers.values()))


def _guarded(task: Callable, case, backend: str) -> dict:
    """Run ``task(case, backend)`` on a worker; an exception becomes a failed result."""
    start = time.perf_counter()
    try:
        result = task(case, backend)
        if not isinstance(result, dict):
            raise TypeError(f"task returned {type(result).__name__}, expected a dict")
        return {"ok": True, "result": result}
    except Exception as exc:  # reported, stored and retried by the next run
        message = " ".join(f"{type(exc).__name__}: {exc}".split())
        return {"ok": False, "error": message, "traceback": traceback.format_exc(),
                "seconds": time.perf_counter() - start}


def run_cases(client, cases: Iterable, on_result: Callable, *, task: Callable | None = None,
              backend: str = "auto", window: int | None = None, retries: int = 2,
              progress: bool = True, label: str = "cases") -> dict:
    """Run cases with a bounded window of futures; call ``on_result`` as each one finishes.

    Parameters
    ----------
    client : distributed.Client
    cases : iterable of CaseSpec
        The cases to run (already filtered to the pending ones).
    on_result : callable
        ``on_result(case, outcome)`` in the coordinator, where ``outcome`` is
        ``{"ok": True, "result": dict}`` or ``{"ok": False, "error": str, ...}``; it writes
        the store. Called once per case, in completion order.
    task : callable, optional
        ``task(case, backend) -> dict``; defaults to :func:`pipeline.tasks.run_case`. Must be
        importable (or picklable by value) on the workers.
    backend : str
        Passed to the task.
    window : int, optional
        Futures in flight; default :func:`default_window`.
    retries : int
        Scheduler-level retries (``Client.submit(retries=)``).
    progress : bool
        Show a tqdm bar on stderr.

    Returns
    -------
    dict
        ``{"done": n, "failed": n}``.
    """
    from distributed import as_completed  # noqa: PLC0415
    from tqdm import tqdm  # noqa: PLC0415

    if task is None:
        from .tasks import run_case as task  # noqa: PLC0415
    cases = list(cases)
    window = window or default_window(client)
    resources = gpu_resources(client, backend)
    token = uuid.uuid4().hex[:8]  # fresh keys: a long-lived scheduler may remember old ones
    todo = iter(cases)
    in_flight = {}  # Future -> CaseSpec

    def submit():
        case = next(todo, None)
        if case is None:
            return None
        fut = client.submit(_guarded, task, case, backend, key=f"case-{case.key}-{token}",
                            resources=resources, retries=retries, pure=False)
        in_flight[fut] = case
        return fut

    counts = {"done": 0, "failed": 0}
    bar = tqdm(total=len(cases), desc=label, unit="case", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    ac = as_completed()
    try:
        for _ in range(window):
            fut = submit()
            if fut is None:
                break
            ac.add(fut)
        for fut in ac:
            case = in_flight.pop(fut)
            try:
                outcome = fut.result()
            except Exception as exc:  # KilledWorker, CancelledError, scheduler errors
                outcome = {"ok": False, "seconds": float("nan"),
                           "error": " ".join(f"{type(exc).__name__}: {exc}".split())}
            fut.release()
            on_result(case, outcome)
            counts["done" if outcome["ok"] else "failed"] += 1
            if not outcome["ok"]:
                bar.write(f"failed: {case.key}: {outcome['error']}", file=sys.stderr)
            bar.update(1)
            nxt = submit()  # refill: at most `window` futures ever in flight
            if nxt is not None:
                ac.add(nxt)
    except BaseException:  # KeyboardInterrupt included: stop the cluster's work too
        for fut in in_flight:
            fut.cancel()
        raise
    finally:
        bar.close()
    return counts


def run_study(study, store: str | None = None, *, backend: str | None = None,
              scheduler: str | None = None, workers: int | None = None,
              task: Callable | None = None, progress: bool = True, client=None):
    """Run every pending case of a study into its store, then open the store.

    Parameters
    ----------
    study : str, path-like or StudySpec
        The study file (validated first: nothing starts if it is malformed).
    store : str, optional
        Store path or fsspec URL; default ``results/<study>.zarr``.
    backend : {"auto", "numpy", "cupy"}, optional
        Overrides the study's ``backend``.
    scheduler : str, optional
        Address of an existing Dask scheduler; overrides ``cluster:``.
    workers : int, optional
        Number of local worker processes; overrides ``cluster.n_workers``.
    task : callable, optional
        ``task(case, backend) -> dict``; default :func:`pipeline.tasks.run_case`.
    progress : bool
        Progress bar on stderr.
    client : distributed.Client, optional
        Use this client instead of starting or joining a cluster.

    Returns
    -------
    xarray.Dataset
        :func:`pipeline.store.open_study` of the store. Failed cases have ``status == -1``
        and their message in ``error``; rerunning resumes (done cases are skipped).

    Raises
    ------
    StudyError, StoreError, ClusterError
        Bad study, a store made by another study, an unreachable cluster. The store is
        not modified in these cases.
    """
    from . import store as st  # noqa: PLC0415
    from .study import StudySpec, load_study  # noqa: PLC0415

    spec = study if isinstance(study, StudySpec) else load_study(study)
    path = str(store or spec.default_store)
    backend = backend or spec.backend
    layout = st.prepare(path, spec, create=False)  # refuses a foreign store before any work
    local = client is None and not (scheduler or spec.cluster.address
                                    or spec.cluster.scheduler_file) \
        and spec.cluster.kind == "local"
    if backend == "cupy" and local:
        get_namespace("cupy")  # BackendUnavailable now rather than one failure per case
    with run_lock(path, f"run {spec.name}"):  # one run per store (StoreError if busy)
        _run_locked(spec, path, layout, backend, scheduler, workers, task, progress, client)
    return st.open_study(path)


def _run_locked(spec, path, layout, backend, scheduler, workers, task, progress, client):
    """:func:`run_study` under the store's lock: run the pending cases into the store."""
    from . import store as st  # noqa: PLC0415

    status = st.read_status(path) if st.exists(path) else None
    todo = [c for c in spec.cases if status is None or status[c.index] != st.STATUS["done"]]
    if not todo:
        st.append_history(path, f"run: all {len(spec.cases)} cases already done")
        return

    def write(case, outcome):
        if outcome["ok"]:
            try:
                st.write_result(path, layout, case.index, outcome["result"])
                return
            except StoreError as exc:  # the result does not fit: nothing was written
                outcome.update(ok=False, error=f"bad task result: {exc}")
        r = outcome.get("result", {})
        st.write_failure(path, layout, case.index, outcome["error"],
                         seconds=outcome.get("seconds", float("nan")),
                         device=r.get("device", ""))

    with contextlib.ExitStack() as stack:
        if client is None:
            client, desc = stack.enter_context(connect(spec.cluster, scheduler=scheduler,
                                                       workers=workers))
        else:
            desc = f"client {client.scheduler.address}"
        st.prepare(path, spec, create=True)
        func = getattr(task, "func", task)  # a functools.partial names its function
        name = getattr(func, "__qualname__", None) if task is not None else None
        line = (f"run {spec.name}: pipeline {st.versions().get('pipeline', '?')} "
                f"(git {st.git_revision()[:12]}), {len(todo)} of {len(spec.cases)} cases "
                f"to run on {desc}, backend {backend}" + (f", task {name}" if name else ""))
        index = st.append_history(path, line)
        start = time.time()
        outcome = "interrupted"
        try:
            counts = run_cases(client, todo, write, task=task, backend=backend,
                               window=spec.cluster.window, retries=spec.cluster.retries,
                               progress=progress, label=spec.name)
            outcome = f"{counts['done']} done, {counts['failed']} failed"
        finally:
            st.set_history(path, index, f"{line} -> {outcome} in {time.time() - start:.1f} s")
