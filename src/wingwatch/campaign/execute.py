"""Running a campaign on dask.distributed: an embedded LocalCluster or an existing cluster.

The client (this process) plans the batches, submits one task per batch,
and writes each batch's results to the store as soon as it arrives, so
workers need no access to the output directory (a remote cluster needs no
shared file system). Robustness:

- a run that raises is recorded with its error by the worker
  (:func:`~wingwatch.campaign.batch.run_batch`) and the others go on;
- a worker process that dies has its batch re-run on another worker by the
  scheduler (up to ``distributed.scheduler.allowed-failures`` times, 3 by
  default); a batch that keeps killing workers is recorded as failed;
- an interrupted campaign keeps every batch already written, and
  ``resume=True`` runs only the runs that have no result yet.

Results do not depend on the number of workers or the batch size: run r of
a point always draws from the streams (seed, r) and its metrics are
computed from its own slice of the batch.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import xarray as xr

from wingwatch.campaign.batch import BatchTask, run_batch
from wingwatch.campaign.config import Campaign
from wingwatch.campaign.plan import Batch, CampaignPlan, plan_campaign
from wingwatch.campaign.store import STATUS_FAILED, CampaignStore
from wingwatch.errors import ScenarioError
from wingwatch.machine import available_cores

__all__ = ["run_campaign", "CampaignReport", "local_cluster", "default_workers", "WORKER_ENVIRONMENT"]

#: Environment of embedded worker processes: one thread each for numba and BLAS (one worker per core).
WORKER_ENVIRONMENT = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                      "OPENBLAS_NUM_THREADS": "1"}

ProgressCallback = Callable[[int, int, int], None]


@dataclass(frozen=True)
class CampaignReport:
    """What a call of :func:`run_campaign` did.

    ``runs_total`` is the campaign's size, ``runs_skipped`` the runs that
    already had results (resume), ``runs_done`` and ``runs_failed`` those
    finished by this call; times are wall-clock seconds.
    """

    directory: Path
    points: int
    runs_total: int
    runs_skipped: int
    runs_done: int
    runs_failed: int
    batch_size: int
    batches: int
    workers: int
    startup_seconds: float
    compute_seconds: float


def default_workers() -> int:
    """One worker per core available to this process."""
    return available_cores()


def local_cluster(n_workers: int | None = None):
    """An embedded LocalCluster of single-threaded worker processes (``n_workers`` default: one per core)."""
    import dask
    from distributed import LocalCluster

    n_workers = default_workers() if n_workers is None else n_workers
    if n_workers < 1:
        raise ScenarioError(f"workers must be >= 1, got {n_workers}")
    # distributed sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, which fixes
    # glibc's mmap threshold: every block's multi-megabyte temporaries are then
    # mapped and unmapped anew (page faults), 1.15-1.35x slower per batch
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                            env=dict(WORKER_ENVIRONMENT))


@contextmanager
def _connect(workers: int | None, scheduler: str | None, client) -> Iterator[tuple[object, int]]:
    """A dask Client and the number of worker threads it offers."""
    from distributed import Client

    if sum(x is not None for x in (scheduler, client)) > 1 or (workers is not None and scheduler is not None):
        raise ScenarioError("give at most one of workers (local cluster), scheduler (address) or client")
    if client is not None:
        yield client, _threads(client)
        return
    if scheduler is not None:
        try:
            remote = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise ScenarioError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        with remote:
            yield remote, _threads(remote)
        return
    with local_cluster(workers) as cluster, Client(cluster) as local:
        yield local, _threads(local)


def _threads(client) -> int:
    workers = client.scheduler_info(n_workers=-1)["workers"] if _takes_n_workers(client) else \
        client.scheduler_info()["workers"]
    return max(1, sum(w.get("nthreads", 1) for w in workers.values()))


def _takes_n_workers(client) -> bool:
    import inspect

    return "n_workers" in inspect.signature(client.scheduler_info).parameters


def _task(plan: CampaignPlan, batch: Batch) -> BatchTask:
    point = plan.points[batch.point]
    config = plan.campaign.config
    return BatchTask(point.index, point.fingerprint, point.scenario, batch.runs, config.metrics, config.trajectories)


def _failed_batch(task: BatchTask, exc: BaseException) -> xr.Dataset:
    """A batch whose task could not complete (e.g. it killed its worker every time)."""
    n = task.runs.size
    message = f"the batch's task failed on the cluster: {exc}"
    return xr.Dataset({"status": ("run", np.full(n, STATUS_FAILED, dtype=np.int8)),
                       "error_type": ("run", np.array([type(exc).__name__] * n, dtype=object)),
                       "error_message": ("run", np.array([message] * n, dtype=object))},
                      coords={"run": task.runs}, attrs={"point": task.point, "fingerprint": task.fingerprint})


def run_campaign(campaign: Campaign, out_dir: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                 client=None, batch_size: int | None = None, resume: bool = False,
                 progress: ProgressCallback | None = None,
                 on_batch: Callable[[Batch, xr.Dataset], None] | None = None,
                 batch_function: Callable[[BatchTask], xr.Dataset] = run_batch) -> CampaignReport:
    """Run (or finish) a campaign and write its results to ``out_dir``.

    Parameters
    ----------
    campaign : Campaign
        From :func:`~wingwatch.campaign.config.load_campaign`.
    out_dir : path
        Results directory (layout in :mod:`wingwatch.campaign.store`).
    workers : int, optional
        Worker processes of the embedded LocalCluster (default: one per core).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``) to run on instead.
    client : distributed.Client, optional
        An existing client to use instead (neither cluster is created nor closed).
    batch_size : int, optional
        Runs per batch (default: the campaign file's, else
        :meth:`CampaignPlan.default_batch_size`).
    resume : bool
        Finish a campaign already started in ``out_dir`` (runs with results are skipped).
    progress : callable, optional
        ``progress(runs_done, runs_total, runs_failed)`` after each batch (counts include skipped runs).
    on_batch : callable, optional
        Called with each batch and its results after they are written.
    batch_function : callable
        What a worker runs per batch (default :func:`~wingwatch.campaign.batch.run_batch`).
    """
    plan = plan_campaign(campaign)
    store = CampaignStore(out_dir)
    store.prepare(plan, resume)
    done = store.finished()
    skipped = sum(len(done.get(p.index, set()) & set(plan.run_indices.tolist())) for p in plan.points)
    started = time.perf_counter()
    with _connect(workers, scheduler, client) as (dask_client, n_workers):
        size = batch_size or campaign.config.batch_size or plan.default_batch_size(n_workers)
        batches = plan.batches(size, done)
        if batches and batch_function is run_batch:
            _warm_up(dask_client, plan.points[batches[0].point].scenario)
        connected = time.perf_counter()
        finished, failed = _execute(dask_client, plan, store, batches, skipped, progress, on_batch, batch_function)
        ended = time.perf_counter()
    return CampaignReport(Path(out_dir), len(plan.points), plan.n_runs, skipped, finished, failed, size, len(batches),
                          n_workers, connected - started, ended - connected)


def _warm_up(client, scenario) -> None:
    """Have every worker import wingwatch and load its compiled kernels before the first batch.

    A fresh worker spends seconds on this (imports, numba's cache); done on
    all workers at once here, it is not paid inside a batch, where it would
    delay whichever worker meets it and skew the progress rate. Failures are
    ignored: the batches report their own errors.
    """
    try:
        client.run(_warm_worker, scenario)
    except Exception:  # noqa: BLE001 - the batches report real problems
        pass


def _warm_worker(scenario) -> None:
    """Simulate one output sample of ``scenario`` (compiles or loads every kernel it uses)."""
    import dataclasses

    sim = scenario.build()
    dataclasses.replace(sim, duration=sim.record_dt).run(2)


def _execute(client, plan, store, batches, skipped, progress, on_batch, batch_function) -> tuple[int, int]:
    from distributed import as_completed

    by_key = {}
    futures = []
    for batch in batches:
        task = _task(plan, batch)
        future = client.submit(batch_function, task, key=f"wingwatch-batch-{task.fingerprint}-{batch.key}-"
                               f"{os.getpid()}-{time.time_ns()}", pure=False)
        by_key[future.key] = (batch, task)
        futures.append(future)
    finished = failed = 0
    if progress is not None:
        progress(skipped, plan.n_runs, 0)
    try:
        for future in as_completed(futures):
            batch, task = by_key[future.key]
            try:
                result = future.result()
            except Exception as exc:  # the task itself failed, e.g. KilledWorker
                result = _failed_batch(task, exc)
            future.release()
            store.write_batch(batch, result)
            finished += batch.runs.size
            failed += int(np.count_nonzero(result["status"].values == STATUS_FAILED))
            if progress is not None:
                progress(skipped + finished, plan.n_runs, failed)
            if on_batch is not None:
                on_batch(batch, result)
    except BaseException:
        client.cancel(futures)
        raise
    return finished, failed
