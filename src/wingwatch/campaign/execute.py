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
  ``resume=True`` runs only the runs that have no result yet;
- a cluster whose workers cannot import wingwatch, or run another version
  of it than this process, is refused before the first batch, and a worker
  of another version that joins later stops the campaign at its first batch
  (:class:`~wingwatch.errors.ClusterError`): results must not depend on
  which worker ran a batch.

Results do not depend on the number of workers or the batch size: run r of
a point always draws from the streams (seed, r) and its metrics are
computed from its own slice of the batch.

Warnings raised on a worker are not shown there: each batch records its own
(:func:`~wingwatch.campaign.batch.recorded_warnings`, stored in its file),
and :class:`CampaignReport` gathers them (:class:`CampaignWarning`), with
those raised while the campaign was planned and its points checked in this
process; what to show is the caller's choice (the command line prints each
once).
"""

from __future__ import annotations

import functools
import logging
import os
import threading
import time
import warnings
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import xarray as xr

from wingwatch.campaign.batch import (BatchTask, batch_warnings, failed_batch, recorded_warnings,
                                      run_batch, with_warnings)
from wingwatch.campaign.cluster import check_connection, connect
from wingwatch.campaign.config import Campaign
from wingwatch.campaign.plan import (Batch, CampaignPlan, SweepPoint, built_setups, check_batch_size, check_points,
                                     plan_campaign, point_message, simulate_first_step)
from wingwatch.campaign.store import STATUS_FAILED, CampaignStore, check_results_directory, with_stored_fingerprints
from wingwatch.errors import ClusterError, caller_stacklevel
from wingwatch.provenance import code_version
from wingwatch.interrupts import held_interrupt

__all__ = ["run_campaign", "check_workers", "CampaignReport", "CampaignWarning", "distinct_warnings"]

ProgressCallback = Callable[[int, int, int], None]


@dataclass(frozen=True)
class CampaignWarning:
    """A distinct warning raised while a campaign's batches were computed: class name, message, and how often.

    ``count``: the times it was raised, summed over the batches; ``batches``:
    the batches that raised it at least once.
    """

    category: str
    message: str
    count: int
    batches: int


def _named_by_point(plan: CampaignPlan, point: int, records: Iterable[tuple[str, str, int]]
                    ) -> list[tuple[str, str, int]]:
    """A batch's (category, message, count) records, each message naming the point (:func:`point_message`)."""
    return [(category, point_message(plan, point, message), count) for category, message, count in records]


def _stored_warnings(plan: CampaignPlan, store: CampaignStore) -> list[list[tuple[str, str, int]]]:
    """The records of the batches written before (resume), named by point as this call's batches are: those the
    store's resume check read (:meth:`~wingwatch.campaign.store.CampaignStore.warnings_before`)."""
    return [_named_by_point(plan, point, records) for point, _, records in store.warnings_before()]


def distinct_warnings(per_batch: Iterable[Iterable[tuple[str, str, int]]]) -> tuple[CampaignWarning, ...]:
    """The distinct warnings over batches, by (category, message), those raised by the most batches first.

    ``per_batch``: for each batch, its (category, message, count) records
    (:func:`~wingwatch.campaign.batch.batch_warnings`).

    >>> found = distinct_warnings([[("W", "b", 1)], [("W", "a", 2), ("W", "b", 1)], [("W", "a", 1)], []])
    >>> [(w.message, w.count, w.batches) for w in found]
    [('a', 3, 2), ('b', 2, 2)]
    """
    counts: Counter = Counter()
    batches: Counter = Counter()
    for records in per_batch:
        seen = Counter()
        for category, message, count in records:
            seen[category, message] += count
        counts.update(seen)
        batches.update(seen.keys())
    order = sorted(counts, key=lambda kind: (-batches[kind], kind))
    return tuple(CampaignWarning(category, message, counts[category, message], batches[category, message])
                 for category, message in order)


@dataclass(frozen=True)
class CampaignReport:
    """What a call of :func:`run_campaign` did.

    ``runs_total`` is the campaign's size, ``runs_skipped`` the runs that
    already had results (resume), ``runs_done`` and ``runs_failed`` those
    finished by this call; times are wall-clock seconds. ``start_method``:
    how the embedded cluster started its workers (``"fork"``, ``"spawn"`` or
    ``"forkserver"``; None on a cluster given by ``scheduler`` or ``client``).
    ``batch_wall_seconds`` and ``batch_cpu_seconds``: the sums over this
    call's batches of their wall-clock time on the worker and of the time
    their thread ran there: a ratio well above 1 means that the workers'
    cores were busy with something else too. ``warnings``: the distinct
    warnings raised while the campaign's batches were computed, gathered
    from this call's batches and, on resume, from the ``earlier_batches``
    batch files written before it (:func:`distinct_warnings`); none of them
    is shown by :func:`run_campaign`, nor are those of ``check_warnings``:
    the warnings raised while the campaign was planned and its points
    checked (their advice, which every batch of the point records again, a
    point whose runs will all fail, settings nothing reads, a resume with
    another version), each distinct one in the order first raised, with the
    times it was (``batches`` 0: raised before any). ``largest_batch``: the
    most runs of a batch this call ran (``batch_size`` is the most it could hold: a
    point's runs still to do may be fewer); ``runs_failed_before``: on
    resume, the failed runs of the batches written before.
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
    start_method: str | None = None
    batch_wall_seconds: float = 0.0
    batch_cpu_seconds: float = 0.0
    warnings: tuple[CampaignWarning, ...] = ()
    earlier_batches: int = 0
    largest_batch: int = 0
    runs_failed_before: int = 0
    check_warnings: tuple[CampaignWarning, ...] = ()


def _task(plan: CampaignPlan, batch: Batch) -> BatchTask:
    """What a worker needs to compute ``batch``: its point's scenario and label, its runs, what to keep."""
    point = plan.points[batch.point]
    config = plan.campaign.config
    return BatchTask(point.index, point.fingerprint, point.scenario, batch.runs, config.metrics, config.trajectories,
                     point.label)


def _failed_batch(task: BatchTask, exc: BaseException) -> xr.Dataset:
    """A batch whose task could not complete: it raised, or it killed its worker every time
    (:func:`~wingwatch.campaign.batch.failed_batch`: its metric variables are there, NaN)."""
    return failed_batch(task, exc, f"the batch's task failed on the cluster: {exc}")


def run_campaign(campaign: Campaign, out_dir: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                 client=None, start_method: str = "auto", batch_size: int | None = None, resume: bool = False,
                 progress: ProgressCallback | None = None,
                 on_batch: Callable[[Batch, xr.Dataset], None] | None = None,
                 batch_function: Callable[[BatchTask], xr.Dataset] = run_batch,
                 on_warning: Callable[[CampaignWarning], None] | None = None,
                 history: str | None = None, on_checked: Callable[[], None] | None = None) -> CampaignReport:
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
        Address of an existing Dask scheduler (``tcp://host:8786``, or ``host:8786`` as dask reads it) to run on
        instead.
    client : distributed.Client, optional
        An existing client to use instead (neither cluster is created nor closed).
    start_method : {"auto", "fork", "forkserver", "spawn"}
        How the embedded cluster starts its workers (:mod:`wingwatch.campaign.cluster`):
        ``auto`` forks them from this process where that is safe, else spawns them.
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
        What a worker runs per batch (default :func:`~wingwatch.campaign.batch.run_batch`); the
        warnings it raises are recorded in the batch's results, as run_batch's own are; when it
        raises, the batch's runs are recorded as failed with its error, and its warnings are kept.
    on_warning : callable, optional
        Called with each warning of planning the campaign and checking its
        points as it is raised (a :class:`CampaignWarning` of count 1), before
        the cluster starts: the command line prints it at once. None are shown
        otherwise; the report lists them (``check_warnings``), as it lists the
        batches' (``warnings``).
    history : str, optional
        The command that runs the campaign (``wingwatch campaign run small.toml --out mc``), recorded with its
        session in the manifest and in the ``history`` of every file written
        (:func:`~wingwatch.provenance.file_attrs`); default: this call, ``wingwatch.campaign.run_campaign`` of the
        campaign's name and ``out_dir``.
    on_checked : callable, optional
        Called once every check has passed (the arguments, ``out_dir`` and,
        on resume, the stored campaign, the points with runs to do), before
        anything is written or the cluster starts: where a caller says what
        a run that is not refused will do (the command line's note that a
        resume extends the stored campaign).

    Raises
    ------
    ScenarioError
        Bad arguments (``out_dir`` a file among them), a sweep point with runs to do that cannot be simulated
        (:func:`~wingwatch.campaign.plan.check_points`), or ``out_dir``
        holding other results (or, on resume, a changed campaign or one
        without some of the stored runs); all before anything is written or
        the cluster starts.
    ClusterError
        The embedded cluster's workers did not start, or a worker cannot run
        the batches (:func:`check_workers`).
    """
    check_connection(workers, scheduler, client, start_method)
    check_results_directory(out_dir)
    if batch_size is not None:
        check_batch_size(batch_size)
    session = _checked_session(campaign, out_dir, resume, history, on_warning)
    if on_checked is not None:
        on_checked()
    if not session.pending:  # a resume of a finished campaign: nothing to run, no cluster to start
        session.store.write_setups(session.plan, session.setups)
        return _report(out_dir, session, **_NOTHING_RUN)
    with connect(workers, scheduler, client, start_method, before_fork=_fork_warm_up(batch_function)) as \
            (dask_client, n_workers, method):
        size, batches = _begun(dask_client, session, campaign, batch_size, n_workers, batch_function)
        connected = time.perf_counter()
        tally = _execute(dask_client, session.plan, session.store, batches, session.skipped, progress, on_batch,
                         batch_function)
        ended = time.perf_counter()
    return _report(out_dir, session, tally.raised, runs_done=tally.finished, runs_failed=tally.failed,
                   batch_size=size, batches=len(batches), workers=n_workers,
                   startup_seconds=connected - session.started, compute_seconds=ended - connected,
                   start_method=method, batch_wall_seconds=tally.timing[0],
                   batch_cpu_seconds=tally.timing[1], largest_batch=max((b.runs.size for b in batches), default=0))


@dataclass(frozen=True)
class _Session:
    """What :func:`run_campaign` found before starting a cluster (:func:`_checked_session`).

    ``previous``: the stored manifest (None for a new campaign); ``done``:
    the runs with results, by point; ``earlier``: the warning records of the
    batches written before, named by point; ``skipped``: the campaign's runs
    that have results; ``pending``: the points with runs to do; ``setups``:
    the set-ups to store, by point index; ``started``: when the start-up
    began (``perf_counter``); ``check_warnings``: those of planning and the
    points' checks (:func:`_counted`).
    """

    plan: CampaignPlan
    store: CampaignStore
    previous: dict | None
    done: dict[int, set[int]]
    earlier: list[list[tuple[str, str, int]]]
    skipped: int
    pending: list[SweepPoint]
    setups: dict[int, xr.Dataset]
    started: float
    check_warnings: tuple[CampaignWarning, ...]


def _checked_session(campaign: Campaign, out_dir: str | Path, resume: bool, history: str | None,
                     on_warning: Callable[[CampaignWarning], None] | None) -> _Session:
    """Plan the campaign, check ``out_dir`` for it and check its points with runs to do, writing nothing.

    All before the cluster starts, so that a refusal costs no cluster; the
    warnings raised meanwhile are kept for the report (and handed to
    ``on_warning``: :func:`_kept_warnings`).
    """
    with _kept_warnings(on_warning) as checked:  # planning's and the points' checks', in the report
        plan = plan_campaign(campaign)
        store = CampaignStore(out_dir, history=_default_history(campaign, out_dir) if history is None else history)
        previous = store.check(plan, resume)  # before the cluster starts; the manifest is written once it can run
        plan = with_stored_fingerprints(plan, previous)
        done = store.finished()
        earlier = _stored_warnings(plan, store) if previous is not None else []
        skipped = _runs_skipped(plan, done)
        started = time.perf_counter()
        pending = _pending_points(plan, done)
        unstored = store.points_without_setup(plan)
        # the points are built here: begin stores their set-ups (those of a finished campaign without any: built
        # silently, its warnings were those of its runs)
        setups = _setups_to_store(plan, pending, unstored) if pending else built_setups(unstored)
    return _Session(plan, store, previous, done, earlier, skipped, pending, setups, started, _counted(checked))


def _default_history(campaign: Campaign, out_dir: str | Path) -> str:
    """The ``history`` of a call given none: the Python call itself."""
    return f"wingwatch.campaign.run_campaign({campaign.config.name!r}, {str(out_dir)!r})"


def _runs_skipped(plan: CampaignPlan, done: dict[int, set[int]]) -> int:
    """The campaign's runs that already have results (resume): those of ``done`` the plan runs."""
    wanted = set(plan.run_indices.tolist())
    return sum(len(done.get(point.index, set()) & wanted) for point in plan.points)


def _fork_warm_up(batch_function: Callable[[BatchTask], xr.Dataset]) -> Callable[[], None] | None:
    """What the embedded cluster calls before forking its workers: load the metrics' kernels in this process so
    that the workers inherit them (check_points has just simulated the points here); nothing for a
    ``batch_function`` other than run_batch, which may not need them."""
    return functools.partial(_warm_up, None) if batch_function is run_batch else None


def _begun(client, session: _Session, campaign: Campaign, batch_size: int | None, n_workers: int,
           batch_function: Callable[[BatchTask], xr.Dataset]) -> tuple[int, list[Batch]]:
    """Once connected: check the workers, begin the store's session, plan the batches and warm the workers up.

    Returns the batch size and the batches. The manifest is written only
    here, once the cluster can run the campaign.
    """
    check_workers(client)
    session.store.begin(session.plan, session.previous, session.setups)
    size = _batch_size(campaign, session.plan, batch_size, n_workers, session.skipped)
    batches = session.plan.batches(size, session.done)
    if batches and batch_function is run_batch:
        _warm_up(session.plan.points[batches[0].point].scenario, client.run)
    return size, batches


def _batch_size(campaign: Campaign, plan: CampaignPlan, batch_size: int | None, n_workers: int, skipped: int) -> int:
    """Runs per batch: ``batch_size`` if given, else the campaign file's, else the plan's default for
    ``n_workers`` and the runs still to do."""
    if batch_size is not None:
        return batch_size
    return campaign.config.batch_size or plan.default_batch_size(n_workers, plan.n_runs - skipped)


#: The report fields of a call that ran nothing (a resume of a finished campaign).
_NOTHING_RUN = {"runs_done": 0, "runs_failed": 0, "batch_size": 0, "batches": 0, "workers": 0,
                "startup_seconds": 0.0, "compute_seconds": 0.0}


def _report(out_dir: str | Path, session: _Session, raised: list[list[tuple[str, str, int]]] | None = None,
            **this_call) -> CampaignReport:
    """The call's report: the session's counts and warnings (of the batches written before, then ``raised``,
    this call's), with ``this_call``'s fields (what it ran, on what cluster, how long)."""
    return CampaignReport(Path(out_dir), len(session.plan.points), session.plan.n_runs, session.skipped,
                          warnings=distinct_warnings(session.earlier + (raised or [])),
                          earlier_batches=len(session.earlier), runs_failed_before=session.store.failed_before,
                          check_warnings=session.check_warnings, **this_call)


@contextmanager
def _kept_warnings(on_warning: Callable[[CampaignWarning], None] | None = None
                   ) -> Iterator[list[tuple[str, str]]]:
    """Keep the warnings raised in the block instead of showing them: yields the list of their (class name,
    message), and hands each to ``on_warning`` as it is raised.

    The caller's filters apply: a warning they ignore is not kept, one they
    make an error raises.
    """
    kept: list[tuple[str, str]] = []

    def keep(message, category, filename, lineno, file=None, line=None) -> None:
        kept.append((category.__name__, str(message)))
        if on_warning is not None:
            on_warning(CampaignWarning(category.__name__, str(message), 1, 0))

    with warnings.catch_warnings():
        warnings.showwarning = keep
        yield kept


def _counted(kept: list[tuple[str, str]]) -> tuple[CampaignWarning, ...]:
    """The distinct warnings of ``kept`` (:func:`_kept_warnings`) in the order first raised, each with how often
    (raised before any batch: ``batches`` 0)."""
    return tuple(CampaignWarning(category, message, count, 0)
                 for (category, message), count in Counter(kept).items())


def check_workers(client) -> None:
    """Refuse a cluster with a worker that cannot import wingwatch's batches or runs another wingwatch version.

    Asks the workers connected now; a worker that joins later (as an
    adaptive cluster's) is checked by each batch it is given, which then
    stops the campaign with the same error. A cluster without workers passes,
    with a RuntimeWarning: its batches wait for workers, as dask's tasks do.

    Raises
    ------
    ClusterError
        Naming each such worker and what it answered.
    """
    answers, expected = client.run(code_version, on_error="return"), code_version()
    if not answers:
        warnings.warn("the Dask cluster has no worker connected: the batches wait until one joins (start one with "
                      f"`dask worker {client.scheduler.address}`)", RuntimeWarning, stacklevel=caller_stacklevel())
    wrong = {address: answer for address, answer in answers.items() if answer != expected}
    if wrong:
        said = "; ".join(f"{address}: " + (f"wingwatch {answer}" if isinstance(answer, str) else
                                            f"cannot import wingwatch.campaign.batch ({answer})")
                         for address, answer in sorted(wrong.items()))
        raise ClusterError(f"{len(wrong)} of the cluster's {len(answers)} worker(s) cannot run this campaign ({said}); "
                           f"every worker needs wingwatch {expected}, the version of this process, "
                           "so that results do not depend on which worker ran a batch")


def _setups_to_store(plan: CampaignPlan, pending: list[SweepPoint], unstored: list[SweepPoint]
                     ) -> dict[int, xr.Dataset]:
    """Check the ``pending`` points (:func:`~wingwatch.campaign.plan.check_points`) and return the set-ups of the
    ``unstored`` ones, those without a set-up file, finished or not: by point index."""
    wanted = {point.index for point in unstored}
    setups = check_points(plan, pending, setups_for=wanted)
    checked = {point.index for point in pending}
    return setups | built_setups(point for point in unstored if point.index not in checked)


def _pending_points(plan: CampaignPlan, done: dict[int, set[int]]) -> list:
    """The sweep points with runs still to do."""
    wanted = set(plan.run_indices.tolist())
    return [point for point in plan.points if wanted - done.get(point.index, set())]


def _here(function: Callable, *args):
    """``function(*args)`` in this process (the local counterpart of ``client.run``)."""
    return function(*args)


def _warm_up(scenario=None, run: Callable = _here) -> None:
    """Have the workers (or this process) import wingwatch and load its compiled kernels before the first batch.

    ``run(function, *args)`` calls :func:`_warm_worker` where it is wanted:
    here by default (before forking, so that the workers inherit what it
    loads), or ``client.run`` for every worker. A fresh spawned worker spends
    seconds on this (imports, numba's cache); done on all workers at once, it
    is not paid inside a batch, where it would delay whichever worker meets it
    and skew the progress rate (a forked worker has it done already and
    returns at once). Failures are ignored: the batches report their own errors.
    """
    try:
        run(_warm_worker, scenario)
    except Exception:  # noqa: BLE001 - the batches report real problems
        pass


def _warm_worker(scenario=None) -> None:
    """Load (or compile, the first time on a machine) every kernel a batch of ``scenario`` uses.

    Simulates one output sample of it (unless ``scenario`` is None), and
    computes the batch metrics of a tiny made-up batch (their kernels take
    seconds to compile, which each worker would otherwise do at its first
    batch). Never raises: an error raised in ``client.run`` has each worker
    log its traceback. Never shows a warning either: the batches record
    those of the scenario.
    """
    from wingwatch.metrics import disturbance_ratios_of_runs, fault_metrics_of_runs

    with recorded_warnings():
        try:
            if scenario is not None:
                simulate_first_step(scenario)
            t, ones = np.array([0.0, 1.0]), np.ones((1, 2, 1, 1))
            fault_metrics_of_runs(t, ones, ones, np.zeros(1), settle=0.0)
            disturbance_ratios_of_runs(t, ones, ones)
        except Exception:  # noqa: BLE001 - the batches report real problems
            pass


def _timed(batch_function: Callable[[BatchTask], xr.Dataset], task: BatchTask, version: str
           ) -> tuple[xr.Dataset, float, float]:
    """``batch_function(task)`` on a worker, with its wall-clock seconds and the CPU seconds of its thread.

    The result records the warnings ``batch_function`` raised outside its own
    recording (:func:`~wingwatch.campaign.batch.with_warnings`; run_batch
    records its own), so that the worker shows none; a ``batch_function``
    that raises gives a failed batch (:func:`_failed_batch`) that still
    records the warnings raised before. Raises
    :class:`~wingwatch.errors.ClusterError` instead on a worker whose
    :func:`~wingwatch.provenance.code_version` is not ``version`` (the
    client's): one that joined after
    :func:`check_workers` asked the others.
    """
    if code_version() != version:
        from distributed import get_worker

        raise ClusterError(f"worker {get_worker().address} runs wingwatch {code_version()}, this campaign's client "
                           f"{version}: it joined the cluster after the check; install the same version on every "
                           "worker and resume")
    started, started_cpu = time.perf_counter(), time.thread_time()
    with recorded_warnings() as raised:
        try:
            result = batch_function(task)
        except Exception as exc:  # noqa: BLE001 - recorded as the batch's failure, with the warnings it raised
            result = _failed_batch(task, exc)
    wall, cpu = time.perf_counter() - started, time.thread_time() - started_cpu
    return with_warnings(result, raised), wall, cpu


def _execute(client, plan: CampaignPlan, store: CampaignStore, batches: list[Batch], skipped: int,
             progress: ProgressCallback | None, on_batch: Callable[[Batch, xr.Dataset], None] | None,
             batch_function: Callable[[BatchTask], xr.Dataset]) -> _Tally:
    """Submit the batches, write each as it arrives; on any exception (Ctrl-C included) cancel those not done.

    Returns the tally of the runs finished and failed, the batches' summed
    timing, and each batch's warnings (:func:`~wingwatch.campaign.batch.batch_warnings`).
    """
    futures, by_key = _submitted(client, plan, batches, batch_function)
    tally = _Tally(plan, skipped, progress)
    tally.start()
    with _lost_results() as lost:
        try:
            _write_as_completed(futures, by_key, store, tally, lost, on_batch)
        except BaseException:
            client.cancel(futures)
            raise
    return tally


def _submitted(client, plan: CampaignPlan, batches: list[Batch], batch_function: Callable[[BatchTask], xr.Dataset]
               ) -> tuple[list, dict[str, tuple[Batch, BatchTask]]]:
    """One task per batch on the cluster, in batch order: the futures, and each one's (batch, task) by its key.

    A key names the batch and is never reused (process id, time), so that
    the scheduler runs a resumed batch again rather than return an old result.
    """
    by_key = {}
    futures = []
    for batch in batches:
        task = _task(plan, batch)
        key = f"wingwatch-batch-{task.fingerprint}-{batch.key}-{os.getpid()}-{time.time_ns()}"
        future = client.submit(_timed, batch_function, task, code_version(), key=key, pure=False)
        by_key[future.key] = (batch, task)
        futures.append(future)
    return futures, by_key


def _write_as_completed(futures: list, by_key: dict[str, tuple[Batch, BatchTask]], store: CampaignStore,
                        tally: _Tally, lost: _LostResults, on_batch: Callable[[Batch, xr.Dataset], None] | None
                        ) -> None:
    """Write each batch's result as its task completes, count it, then hand it to ``on_batch``."""
    from distributed import as_completed

    for future in as_completed(futures):
        batch, task = by_key[future.key]
        result, seconds = _batch_result(future, task)
        _warn_of_lost_results(lost.taken(), by_key, tally.plan)
        _write_counted(store, tally, batch, result, seconds)
        if on_batch is not None:
            on_batch(batch, result)


def _batch_result(future, task: BatchTask) -> tuple[xr.Dataset, tuple[float, float]]:
    """A completed task's batch and its (wall, CPU) seconds, then the future released.

    A task that failed itself (e.g. KilledWorker) gives a failed batch
    (:func:`_failed_batch`, 0 s); a :class:`~wingwatch.errors.ClusterError`
    (a worker that cannot run the campaign) stops the campaign, as
    :func:`check_workers` would have.
    """
    try:
        result, *seconds = future.result()
    except ClusterError:
        raise
    except Exception as exc:  # the task itself failed, e.g. KilledWorker
        result, seconds = _failed_batch(task, exc), (0.0, 0.0)
    future.release()
    return result, seconds


def _write_counted(store: CampaignStore, tally: _Tally, batch: Batch, result: xr.Dataset, seconds) -> None:
    """Write a batch and count it (:meth:`_Tally.add`); a Ctrl-C meanwhile is held until both are done, then
    stops the campaign (KeyboardInterrupt): a batch file is never left half written."""
    with held_interrupt():  # the batch written and counted, even when a Ctrl-C stops here
        store.write_batch(batch, result)
        tally.add(batch, result, seconds)


@dataclass
class _Tally:
    """This call's batches as they are written: runs finished and failed, the summed (wall, CPU) seconds on the
    workers, and each batch's warning records named by point; reported to ``progress`` after each batch."""

    plan: CampaignPlan
    skipped: int
    progress: ProgressCallback | None
    finished: int = 0
    failed: int = 0
    timing: list[float] = field(default_factory=lambda: [0.0, 0.0])
    raised: list[list[tuple[str, str, int]]] = field(default_factory=list)

    def start(self) -> None:
        """Report the runs done before any batch: those skipped."""
        if self.progress is not None:
            self.progress(self.skipped, self.plan.n_runs, 0)

    def add(self, batch: Batch, result: xr.Dataset, seconds) -> None:
        """Count a written batch and report the progress (counts include the skipped runs)."""
        self.timing = [total + part for total, part in zip(self.timing, seconds)]
        self.finished += batch.runs.size
        self.failed += int(np.count_nonzero(result["status"].values == STATUS_FAILED))
        self.raised.append(_named_by_point(self.plan, batch.point, batch_warnings(result)))
        if self.progress is not None:
            self.progress(self.skipped + self.finished, self.plan.n_runs, self.failed)


#: dask's log records of a result that could not be fetched from the worker that computed it (that worker was
#: lost): the client's "Couldn't gather 1 keys, rescheduling (...)", the scheduler's "Couldn't gather keys: ...".
_LOST_RESULT_RECORDS = {"distributed.client": "Couldn't gather %s keys, rescheduling %s",
                        "distributed.scheduler": "Couldn't gather keys: %s"}


class _LostResults(logging.Filter):
    """Drops dask's records of results lost with their worker (:data:`_LOST_RESULT_RECORDS`), keeping their keys
    for the campaign's own message (:func:`_warn_of_lost_results`); lets every other record through."""

    def __init__(self) -> None:
        super().__init__()
        self._keys: list[str] = []
        self._lock = threading.Lock()

    def filter(self, record: logging.LogRecord) -> bool:
        if record.msg != _LOST_RESULT_RECORDS.get(record.name):
            return True
        keys = record.args if isinstance(record.args, Mapping) else (record.args or ((),))[-1]
        with self._lock:
            self._keys.extend(str(key) for key in keys)
        return False

    def taken(self) -> list[str]:
        """The keys recorded since the last call, each once."""
        with self._lock:
            keys, self._keys = list(dict.fromkeys(self._keys)), []
        return keys


@contextmanager
def _lost_results() -> Iterator[_LostResults]:
    """A :class:`_LostResults` filter on dask's client and scheduler loggers for the block."""
    lost = _LostResults()
    loggers = [logging.getLogger(name) for name in _LOST_RESULT_RECORDS]
    for logger in loggers:
        logger.addFilter(lost)
    try:
        yield lost
    finally:
        for logger in loggers:
            logger.removeFilter(lost)


def _warn_of_lost_results(keys: list[str], by_key: dict, plan: CampaignPlan) -> None:
    """Warn (RuntimeWarning) of each batch of ``keys`` whose result was lost with its worker and is computed
    again: the campaign's own line for dask's "Couldn't gather 1 keys, rescheduling (...)"."""
    for key in keys:
        if key in by_key:
            batch, _ = by_key[key]
            warnings.warn(point_message(plan, batch.point, f"batch {batch.key}: the worker that computed it was lost "
                                        "before its result reached this process; the scheduler runs it again"),
                          RuntimeWarning, stacklevel=caller_stacklevel())
