"""One batch of a campaign: simulate consecutive runs of a sweep point, keep metrics.

This is what a worker executes. A batch is one vectorised
:meth:`~wingwatch.simulate.Simulation.run` call; if it fails, each run is
simulated alone so that only the runs that fail are recorded as failed (with
the exception's type and message) and the others keep their results. The
returned Dataset has a ``run`` dimension and holds:

- ``status`` (run): 0 for a run that succeeded, 1 for a failed one; ``error_type`` and
  ``error_message`` (run): empty strings for runs that succeeded;
- one variable per kept fault metric, dims (run, agent, fault), NaN for failed runs, in every batch
  (:func:`kept_metrics`): one whose point's design is infeasible has them on the agents and fault
  channels of the point's scenario;
- one variable per kept detection metric (:data:`wingwatch.detection.RATE_METRICS`), dims (run, agent),
  NaN for failed runs;
- ``disturbance_peak_ratio``, ``disturbance_pointwise_max_ratio``,
  ``disturbance_envelope_ratio_max`` (run): :func:`wingwatch.metrics.disturbance_ratio`
  of the run's d against the d of the same run without wind (same damage
  draws, wind switched off), NaN at points without wind;
- decimated trajectories ``traj_<name>`` (run, traj_time, ...) when asked for (none where no run was
  simulated);
- the distinct warnings raised while the batch was computed, dimension
  ``warning`` (:func:`recorded_warnings`, :func:`batch_warnings`):
  ``warning_category`` (the class name, as ``error_type`` is the
  exception's), ``warning_message`` and ``warning_count``, the times it was
  raised. Warnings are per batch, not per run: those of building the point's
  simulation belong to every batch of the point (the simulation is built
  once per worker thread, and its build's warnings are kept with it and
  recorded by each batch that uses it, so that what a batch records does not
  depend on which worker ran it), and a batch re-run run by run after a
  failure counts those of its failed attempt too.

Every metric variable (fault, detection, disturbance ratio) has the CF
attributes ``long_name`` and ``units``: an error of f is in its fault
channel's unit, and where the model gives none (or its channels differ) a
``comment`` says so instead
(:func:`~wingwatch.campaign.metric_labels.metric_attrs`). The Dataset's
attributes name the sweep point (``point``, ``point_label``), its
fingerprint and seed, and the wingwatch that computed it
(:func:`~wingwatch.provenance.code_version`); the campaign's store adds when
the file was written and by which command
(:func:`~wingwatch.provenance.file_attrs`).
"""

from __future__ import annotations

import os
import sys
import threading
import warnings
from collections import Counter
from collections.abc import Collection, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import xarray as xr

from wingwatch.campaign.config import MetricsSection, TrajectorySection, recorded_variables
from wingwatch.campaign.metric_labels import metric_attrs
from wingwatch.detection import RATE_METRICS, detection_metrics_over_runs, detection_rates
from wingwatch.errors import SimulationError
from wingwatch.metrics import (disturbance_ratios_of_runs, fault_metrics_of_runs, fault_reference, finite_runs,
                               non_finite_message, window_ends)
from wingwatch.provenance import code_version, source_digest
from wingwatch.results import fault_onsets
from wingwatch.scenario import Scenario
from wingwatch.signals import DisturbanceModel
from wingwatch.simulate import Simulation
from wingwatch.timing import ShortRunWarning

__all__ = ["BatchTask", "run_batch", "code_version", "source_digest", "RATIO_VARIABLES", "recorded_warnings",
           "with_warnings", "batch_warnings", "WARNING_VARIABLES", "OUTCOME_ATTRS", "kept_metrics",
           "failed_batch"]

#: Per-run variables holding the readings of :func:`wingwatch.metrics.disturbance_ratio`.
RATIO_VARIABLES = {"peak_ratio": "disturbance_peak_ratio", "pointwise_max_ratio": "disturbance_pointwise_max_ratio",
                   "envelope_ratio_max": "disturbance_envelope_ratio_max"}

#: The variables on dimension ``warning`` of a batch's results: class name, message, times raised.
WARNING_VARIABLES = ("warning_category", "warning_message", "warning_count")

#: The attributes of a batch's per-run outcome variables (and of the campaign's results, where a run not yet
#: run has status 2): ``status`` is 0 ok, 1 failed, 2 missing.
OUTCOME_ATTRS = {
    "status": {"long_name": "run status", "flag_values": np.array([0, 1, 2], dtype=np.int8),
               "flag_meanings": "ok failed missing"},
    "error_type": {"long_name": "class of the exception the run failed with ('': none)"},
    "error_message": {"long_name": "message of the exception the run failed with ('': none)"},
}

_built = threading.local()  # per worker thread: fingerprint -> (Simulation or the exception building it raised,
#                             the warnings building it raised)


@dataclass(frozen=True)
class BatchTask:
    """Everything a worker needs to run one batch (picklable, no file access)."""

    point: int
    fingerprint: str
    scenario: Scenario
    runs: np.ndarray
    metrics: MetricsSection
    trajectories: TrajectorySection
    label: str = ""  # the sweep point's label (``wind=True, estimator_mu=2``)


def _simulation(task: BatchTask) -> tuple[Simulation | Exception, list[warnings.WarningMessage]]:
    """The point's Simulation (or the exception building it raised) and the warnings building it raised.

    Built once per worker thread (a design may take seconds), the warnings
    kept with it: each batch of the point records them.
    """
    cache = getattr(_built, "cache", None)
    if cache is None:
        cache = _built.cache = {}
    if task.fingerprint not in cache:
        if len(cache) >= 4:
            cache.pop(next(iter(cache)))
        with recorded_warnings() as raised:
            try:
                outcome = task.scenario.build()
            except Exception as exc:  # recorded for every run of the point
                outcome = exc
        cache[task.fingerprint] = outcome, raised
    return cache[task.fingerprint]


def _simulate(sim: Simulation, runs: np.ndarray, variables: Collection[str] | None = None
              ) -> tuple[list[xr.Dataset], dict[int, Exception]]:
    """Results of a batch as Datasets with a ``run`` dimension, isolating failing runs by re-running them alone.

    One Dataset for a batch that succeeds, else one per run that succeeds
    alone; and the exception of every run that failed. ``variables``: the
    trajectory variables to record (default all).
    """
    try:
        ds = sim.run(runs, variables=variables)
        if "run" not in ds.dims:
            ds = ds.expand_dims(run=runs)
        return [ds], {}
    except Exception as exc:
        if runs.size == 1:
            return [], {int(runs[0]): exc}
    good, bad = [], {}
    for r in runs:
        single_good, single_bad = _simulate(sim, np.array([r]), variables)
        good.extend(single_good)
        bad.update(single_bad)
    return good, bad


def _without_wind(sim: Simulation, runs: list[int], n_records: int) -> xr.DataArray:
    """The runs' disturbance d with the wind switched off, at the record instants: dims (run, time, agent, disturbance).

    The damage draws are unchanged. One DisturbanceModel for the whole batch:
    run r draws from its own streams (seed, r), so the values are those of a
    model reset for r alone.
    """
    model = DisturbanceModel(sim.disturbances.n_disturbances, sim.disturbances.damage, None)
    model.reset(sim.seed, np.asarray(runs, dtype=np.int64), sim.topology.n_agents)
    times = np.arange(n_records) * sim.record_every * sim.dt  # the simulator's step start times
    d, _ = model.values(times)
    return xr.DataArray(d, dims=("time", "run", "agent", "disturbance"),
                        coords={"run": np.asarray(runs, dtype=np.int64)}).transpose("run", ...)


def _chunk_metrics(chunk: xr.Dataset, calm: xr.DataArray | None, task: BatchTask,
                   errors: dict[int, Exception]) -> dict[int, dict[str, np.ndarray]]:
    """Kept metrics of every run of ``chunk`` (name -> value); a run whose metrics fail goes to ``errors``.

    ``calm``: the runs' d without wind (:func:`_without_wind`; None: no wind,
    the disturbance ratios are NaN). The metrics of all the chunk's runs are
    computed at once, as arrays with a run axis (a run's values do not depend
    on the others); a run whose trajectories are not finite is left out with
    the error it would raise alone.
    """
    onset = fault_onsets(chunk)  # the scenario's, the same for every run (expand_dims gives it a run axis)
    t, onsets = chunk["time"].values, (onset.isel(run=0) if "run" in onset.dims else onset).values  # (N, q)
    runs = chunk["run"].values
    read = {"f": fault_reference(chunk), "f_hat": chunk["f_hat"]} | (
        {"d": chunk["d"]} if task.metrics.disturbance_ratio else {})
    arrays = {name: values.transpose("run", "time", ...).values for name, values in read.items()}
    if "d" in arrays and calm is not None:
        same_runs = np.array_equal(calm["run"].values, runs)  # the usual case: no copy, time-major as d
        arrays["d_without_wind"] = (calm if same_runs else calm.sel(run=runs)).values
    good = np.ones(runs.size, dtype=bool)
    for name, values in arrays.items():  # in the order a run alone would check them
        finite = finite_runs(values)
        for run in runs[good & ~finite].tolist():
            errors[run] = SimulationError(non_finite_message(name.removesuffix("_without_wind")))
        good &= finite
    if not good.any():
        return {}
    ends = window_ends(chunk)
    ends = None if ends is None else np.broadcast_to(ends, (runs.size, chunk.sizes["agent"]))[good]
    if not good.all():
        arrays = {name: values[good] for name, values in arrays.items()}
    try:
        per_run = _runs_metrics(t, arrays, onsets, ends, chunk["agent"].values.tolist(), task)
        if task.metrics.detection:
            per_run |= {name: values[good] for name, values in _detection_metrics(chunk, task).items()}
    except Exception as exc:
        errors.update(dict.fromkeys(runs[good].tolist(), exc))
        return {}
    return {run: {name: values[k] for name, values in per_run.items()} for k, run in enumerate(runs[good].tolist())}


def _runs_metrics(t, arrays: dict[str, np.ndarray], onsets, ends, agents: list, task: BatchTask
                  ) -> dict[str, np.ndarray]:
    """Kept metrics of R runs from their arrays (R, T, ...): name -> (R, agent, fault) or (R,).

    ``arrays`` holds ``f`` and ``f_hat``, and ``d`` and ``d_without_wind`` for
    the disturbance ratios (NaN without ``d_without_wind``: no wind), of finite
    runs only (:func:`_chunk_metrics` checked them); ``ends`` (R, N) the agents'
    departure times (None: none recorded).
    """
    config = task.metrics
    per_run = {}
    if config.fault:  # none kept: a window without records is no failure
        with warnings.catch_warnings():  # a window after the last record: the point's check warned of it
            warnings.simplefilter("ignore", ShortRunWarning)
            per_run = fault_metrics_of_runs(t, arrays["f"], arrays["f_hat"], onsets, settle=config.settle,
                                            tolerance_fraction=config.tolerance_fraction, hold=config.hold,
                                            agents=agents, ends=ends, known_finite=True)
    out = {name: per_run[name][:, config.kept_positions(agents)] for name in config.fault}
    if config.disturbance_ratio:
        n_runs = arrays["f"].shape[0]
        ratios = (disturbance_ratios_of_runs(t, arrays["d_without_wind"], arrays["d"], known_finite=True)
                  if "d_without_wind" in arrays
                  else dict.fromkeys(RATIO_VARIABLES, np.full(n_runs, np.nan)))
        out.update({variable: ratios[key] for key, variable in RATIO_VARIABLES.items()})
    return out


def _detection_metrics(chunk: xr.Dataset, task: BatchTask) -> dict[str, np.ndarray]:
    """The kept detection metrics of every run of ``chunk``: name -> (R, kept agents)."""
    # one run's results, given a run axis by _simulate, hold their events over (run, event): a single run's
    events = chunk.isel(run=0) if "run" in chunk["event_time"].dims else chunk
    rates = detection_rates(detection_metrics_over_runs(events))
    kept = task.metrics.kept_positions(chunk["agent"].values.tolist())
    return {name: rates[name][:, kept] for name in task.metrics.detection}


def _trajectories(ds: xr.Dataset, config: TrajectorySection, agents: list[str]) -> dict[str, xr.DataArray]:
    step = int(round(config.every / float(ds.attrs["record_dt"])))
    kept = ds.sel(agent=agents).isel(time=slice(None, None, max(step, 1))).rename(time="traj_time")
    return {f"traj_{name}": kept[name] for name in config.variables if name in kept}


def run_batch(task: BatchTask) -> xr.Dataset:
    """Simulate the batch and return its per-run metrics, errors, trajectories and warnings (see module docstring).

    Shows no warning: those raised while the batch is computed are in the
    returned Dataset (:func:`recorded_warnings`), whether its runs succeed
    or fail.
    """
    with recorded_warnings() as raised:
        sim, built = _simulation(task)
        results = _batch_results(task, sim)
    return with_warnings(results, [*built, *raised])


def _batch_results(task: BatchTask, sim: Simulation | Exception) -> xr.Dataset:
    """The batch's per-run metrics, errors and trajectories from the point's Simulation (or why it cannot be built)."""
    runs = np.asarray(task.runs, dtype=np.int64)
    errors: dict[int, Exception] = {}
    chunks: list[xr.Dataset] = []
    if isinstance(sim, Exception):
        errors = {int(r): sim for r in runs}
    else:
        chunks, errors = _simulate(sim, runs, recorded_variables(task.metrics, task.trajectories))
    simulated = [run for chunk in chunks for run in chunk["run"].values.tolist()]
    calm = None
    if simulated and task.metrics.disturbance_ratio and sim.disturbances.wind is not None:
        try:
            calm = _without_wind(sim, simulated, chunks[0].sizes["time"])
        except Exception as exc:  # recorded for every run, as a per-run metric failure would be
            errors.update(dict.fromkeys(simulated, exc))
            chunks = []
    per_run: dict[int, dict] = {}
    for chunk in chunks:
        per_run.update(_chunk_metrics(chunk, calm, task, errors))
    return _assemble(task, runs, chunks, per_run, errors)


def _assemble(task, runs, chunks, per_run, errors) -> xr.Dataset:
    """The batch's Dataset: status and errors per run, every kept metric (NaN where a run failed, in every batch,
    even one whose runs all failed) and the kept trajectories of the runs simulated."""
    variables = {
        "status": ("run", np.array([int(r in errors) for r in runs], dtype=np.int8), OUTCOME_ATTRS["status"]),
        "error_type": ("run", np.array([type(errors[r]).__name__ if r in errors else "" for r in runs], dtype=object),
                       OUTCOME_ATTRS["error_type"]),
        "error_message": ("run", np.array([str(errors[r]) if r in errors else "" for r in runs], dtype=object),
                          OUTCOME_ATTRS["error_message"]),
    }
    ds = xr.Dataset(variables, coords={"run": runs})
    agents, faults, fault_units = _metric_channels(task, chunks)
    for name in kept_metrics(task.metrics):
        dims = ("run",) + _METRIC_CHANNELS.get(name, ("agent", "fault"))
        data = np.full((runs.size,) + tuple(len(agents if dim == "agent" else faults) for dim in dims[1:]), np.nan)
        for k, r in enumerate(runs):
            if r in per_run:
                data[k] = per_run[r][name]
        ds[name] = (dims, data, metric_attrs(name, dict(zip(faults, fault_units))))
    ds = ds.assign_coords(agent=agents, fault=faults)
    if task.trajectories.keep and chunks:
        ds = ds.merge(_batch_trajectories(runs, chunks, set(per_run), task.trajectories, agents))
    ds.attrs.update({"point": task.point, "point_label": task.label, "fingerprint": task.fingerprint,
                     "seed": task.scenario.seed, "wingwatch_version": code_version()})
    return ds


def failed_batch(task: BatchTask, error: Exception, message: str | None = None) -> xr.Dataset:
    """The results of a batch whose every run failed with ``error``: as :func:`run_batch` gives them, every kept
    metric NaN, the error's class name and ``message`` (default: the error's own) for each run.

    Parameters
    ----------
    task : BatchTask
        The batch.
    error : Exception
        Why its runs failed (the task raised on the cluster, or killed its worker every time).
    message : str, optional
        The runs' ``error_message``.
    """
    runs = np.asarray(task.runs, dtype=np.int64)
    results = _assemble(task, runs, [], {}, dict.fromkeys(runs.tolist(), error))
    if message is None:
        return results
    return results.assign(error_message=("run", np.array([message] * runs.size, dtype=object),
                                         OUTCOME_ATTRS["error_message"]))


#: The dimensions after ``run`` of the metric variables that are not per agent and fault channel.
_METRIC_CHANNELS = {**dict.fromkeys(RATIO_VARIABLES.values(), ()), **dict.fromkeys(RATE_METRICS, ("agent",))}


def kept_metrics(config: MetricsSection) -> list[str]:
    """The metric variables a batch holds for the ``[metrics]`` settings ``config``, in their order in its file:
    the fault metrics, the disturbance ratios (with ``disturbance_ratio``), the detection metrics.

    Parameters
    ----------
    config : MetricsSection
        The campaign's ``[metrics]``.
    """
    ratios = list(RATIO_VARIABLES.values()) if config.disturbance_ratio else []
    return [*config.fault, *ratios, *config.detection]


def _metric_channels(task: BatchTask, chunks: list[xr.Dataset]) -> tuple[list, list, list]:
    """The kept agents, the fault channels and their units of the batch's metrics: as its simulated runs record
    them, else (no run simulated: its design is infeasible, or every run diverged) as the point's scenario
    gives them; none where even its model or graph cannot be built."""
    if chunks:
        sample = chunks[0]
        agents, faults = list(sample["agent"].values), sample["fault"].values.tolist()
        units = sample["fault_units"].values.tolist()
    else:
        try:
            model, topology = task.scenario.build_model(), task.scenario.build_topology()
        except Exception:  # noqa: BLE001 - the runs' error says why; the metrics have no channel then
            return [], [], []
        agents, faults, units = list(topology.labels), list(model.fault_names), list(model.fault_units)
    return (list(task.metrics.agents) if task.metrics.agents else agents), faults, units


def _batch_trajectories(runs, chunks, kept_runs, config, agents) -> xr.Dataset:
    """Decimated trajectories of the runs in ``kept_runs`` (NaN for the others), variables (run, traj_time, ...)."""
    row = {int(r): k for k, r in enumerate(runs)}
    data, templates = {}, {}
    for chunk in chunks:
        chunk_runs = chunk["run"].values.tolist()
        for name, array in _trajectories(chunk, config, agents).items():
            array = array.transpose("run", ...)
            if name not in data:
                data[name], templates[name] = np.full((runs.size,) + array.shape[1:], np.nan), array
            for j, run in enumerate(chunk_runs):
                if run in kept_runs:
                    data[name][row[run]] = array.values[j]
    out = {}
    for name, template in templates.items():
        dims = template.dims[1:]
        coords = {key: (coord.dims, coord.values, coord.attrs) for key, coord in template.coords.items()
                  if coord.dims and set(coord.dims) <= set(dims)}  # with the channels' units (state_units, ...)
        out[name] = xr.DataArray(data[name], dims=("run",) + dims, coords=coords, attrs=template.attrs)
    return xr.Dataset(out, coords={"run": runs})


# --- warnings -----------------------------------------------------------------------------------------------------
class _Capture:
    """The process-wide state of :func:`recorded_warnings`: how many blocks record, and what they replaced."""

    lock = threading.Lock()
    depth = 0  # blocks recording now, over all threads
    saved: warnings.catch_warnings | None = None  # the filters and display before the first of them
    shown_by = None  # the display (warnings.showwarning) that the threads not recording keep
    logs = threading.local()  # per thread: the lists of the blocks recording in it, innermost last


def _shares_process_with_a_client() -> bool:
    """True where a batch's recording would swap the warning state of a user's process: a dask worker thread
    (a task, or the event loop of ``client.run``) in a process that runs a dask Client or Scheduler of its own.

    A worker process forked from the campaign's process holds copies of its
    Scheduler and Client, which run nothing there (:data:`_INHERITED`); they do
    not count. A call that is no dask task, in the main thread or in a
    thread without an event loop (``run_batch`` called directly), records,
    as ``catch_warnings`` would.
    """
    if "distributed" not in sys.modules:
        return False
    from distributed import Client, Scheduler, get_worker

    try:
        get_worker()
    except ValueError:  # no task: a direct call, or client.run on the event loop of a threaded cluster
        if threading.current_thread() is threading.main_thread() or not _in_event_loop():
            return False
    live = {id(instance) for instance in (*Client._instances, *Scheduler._instances)}
    return bool(live - _INHERITED)


def _in_event_loop() -> bool:
    """Whether this thread runs an asyncio event loop now (dask's, for a function of ``client.run``)."""
    import asyncio

    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return False
    return True


#: ids of the dask Clients and Schedulers this process inherited through fork (copies that run nothing here).
_INHERITED: set[int] = set()


def _note_inherited() -> None:
    """In a child just forked: the dask objects that exist now are the parent's."""
    distributed = sys.modules.get("distributed")
    if distributed is not None:
        _INHERITED.update(id(instance) for instance in (*distributed.Client._instances,
                                                        *distributed.Scheduler._instances))


os.register_at_fork(after_in_child=_note_inherited)


def _route(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` while a block records: into the innermost log of this thread, else shown as before."""
    logs = getattr(_Capture.logs, "stack", None)
    if logs:
        logs[-1].append(warnings.WarningMessage(message, category, filename, lineno, file, line))
    else:
        _Capture.shown_by(message, category, filename, lineno, file, line)


@contextmanager
def recorded_warnings() -> Iterator[list[warnings.WarningMessage]]:
    """Record the warnings this thread raises in the block, each time it raises one, and show none of them.

    Yields the list they are appended to (:class:`warnings.WarningMessage`);
    a block inside another records only what is raised inside it. This is
    ``warnings.catch_warnings(record=True)`` with ``simplefilter("always")``
    (no filter of the process, nor Python's once-per-place display, changes
    what a batch records), made safe for a worker that runs batches in
    several threads (a remote cluster's ``--nthreads 2``; the embedded
    cluster runs one thread per worker). Those contexts save and restore the
    process's filters and display, so two of them overlapping in time would
    hand one thread's warnings to the other and show, or record for ever,
    those raised after the first ends. Here the first block to begin, in any
    thread, saves them, sets ``always`` and a display that gives each
    warning to the innermost block of the thread that raised it; the last
    block to end restores them. Meanwhile a warning of a thread that records
    nothing (the worker's event loop) is shown as before, though past the
    filter ``always`` too. Code in a block that sets filters of its own
    (``catch_warnings`` around a solver message to ignore) sets them for
    every thread until it ends.

    A dask worker thread in a process that also runs a Client or a
    Scheduler (``LocalCluster(processes=False)``, a notebook's threaded
    cluster) records nothing and leaves the warnings alone: there the
    process's warning state is also the user's, whose own blocks
    (``pytest.warns``, ``catch_warnings``) the saving and restoring above
    would undo. The warnings of its batches are then shown as any warning
    of that process is, and the batch files record none.
    """
    log: list[warnings.WarningMessage] = []
    if _shares_process_with_a_client():
        yield log
        return
    with _Capture.lock:
        if _Capture.depth == 0:
            _Capture.saved = warnings.catch_warnings()
            _Capture.saved.__enter__()
            warnings.simplefilter("always")
            if warnings.showwarning is not _route:
                _Capture.shown_by = warnings.showwarning
            warnings.showwarning = _route
        _Capture.depth += 1
    stack = getattr(_Capture.logs, "stack", None)
    if stack is None:
        stack = _Capture.logs.stack = []
    stack.append(log)
    try:
        yield log
    finally:
        stack.pop()
        with _Capture.lock:
            _Capture.depth -= 1
            if _Capture.depth == 0:
                _Capture.saved.__exit__(None, None, None)


def batch_warnings(results) -> list[tuple[str, str, int]]:
    """(category, message, count) of each distinct warning a batch's results record; none for a batch without.

    ``results``: a batch Dataset (:func:`run_batch`, or a batch file of a
    campaign), or a batch file opened with ``netCDF4.Dataset`` (the resume
    check reads its warnings in the pass that counts its failed runs). A
    batch whose task failed on the cluster, or a file written by a wingwatch
    that did not record warnings, records none.
    """
    if WARNING_VARIABLES[0] not in results.variables:
        return []
    category, message, count = (np.asarray(results[name][:]) for name in WARNING_VARIABLES)
    return list(zip(category.astype(str).tolist(), message.astype(str).tolist(), count.astype(np.int64).tolist()))


def with_warnings(results: xr.Dataset, raised: Iterable[warnings.WarningMessage]) -> xr.Dataset:
    """``results`` (a batch's) recording the warnings ``raised`` too, counted by (category name, message).

    Adds to those it records already (:func:`batch_warnings`); the
    variables are :data:`WARNING_VARIABLES`, on dimension ``warning``, in the
    order the warnings were first raised.
    """
    counts = Counter({(category, message): count for category, message, count in batch_warnings(results)})
    counts.update((item.category.__name__, str(item.message)) for item in raised)
    kinds = list(counts)
    return results.drop_dims("warning", errors="ignore").assign({
        "warning_category": ("warning", np.array([category for category, _ in kinds], dtype=str),
                             {"long_name": "class of a warning raised while the batch was computed"}),
        "warning_message": ("warning", np.array([message for _, message in kinds], dtype=str),
                            {"long_name": "message of a warning raised while the batch was computed"}),
        "warning_count": ("warning", np.array([counts[kind] for kind in kinds], dtype=np.int64),
                          {"long_name": "times the warning was raised while the batch was computed",
                           "units": "1"}),
    })
