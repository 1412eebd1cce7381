"""One batch of a campaign: simulate consecutive runs of a sweep point, keep metrics.

This is what a worker executes. A batch is one vectorised
:meth:`~wingwatch.simulate.Simulation.run` call; if it fails, each run is
simulated alone so that only the runs that fail are recorded as failed (with
the exception's type and message) and the others keep their results. The
returned Dataset has a ``run`` dimension and holds:

- ``status`` (run): 0 for a run that succeeded, 1 for a failed one; ``error_type`` and
  ``error_message`` (run): empty strings for runs that succeeded;
- one variable per kept fault metric, dims (run, agent, fault), NaN for failed runs;
- ``disturbance_peak_ratio``, ``disturbance_pointwise_max_ratio``,
  ``disturbance_envelope_ratio_max`` (run): :func:`wingwatch.metrics.disturbance_ratio`
  of the run's d against the d of the same run without wind (same damage
  draws, wind switched off), NaN at points without wind;
- decimated trajectories ``traj_<name>`` (run, traj_time, ...) when asked for.
"""

from __future__ import annotations

import threading
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
import xarray as xr

from wingwatch.campaign.config import MetricsSection, TrajectorySection, recorded_variables
from wingwatch.metrics import disturbance_ratio_of_arrays, fault_metrics_of_arrays
from wingwatch.scenario import Scenario
from wingwatch.signals import DisturbanceModel
from wingwatch.simulate import Simulation

__all__ = ["BatchTask", "run_batch", "RATIO_VARIABLES"]

#: Per-run variables holding the readings of :func:`wingwatch.metrics.disturbance_ratio`.
RATIO_VARIABLES = {"peak_ratio": "disturbance_peak_ratio", "pointwise_max_ratio": "disturbance_pointwise_max_ratio",
                   "envelope_ratio_max": "disturbance_envelope_ratio_max"}

_built = threading.local()  # per worker thread: fingerprint -> Simulation or the exception building it raised


@dataclass(frozen=True)
class BatchTask:
    """Everything a worker needs to run one batch (picklable, no file access)."""

    point: int
    fingerprint: str
    scenario: Scenario
    runs: np.ndarray
    metrics: MetricsSection
    trajectories: TrajectorySection


def _simulation(task: BatchTask) -> Simulation:
    """The point's Simulation, built once per worker thread (a design may take seconds)."""
    cache = getattr(_built, "cache", None)
    if cache is None:
        cache = _built.cache = {}
    if task.fingerprint not in cache:
        if len(cache) >= 4:
            cache.pop(next(iter(cache)))
        try:
            cache[task.fingerprint] = task.scenario.build()
        except Exception as exc:  # recorded for every run of the point
            cache[task.fingerprint] = exc
    outcome = cache[task.fingerprint]
    if isinstance(outcome, Exception):
        raise outcome
    return outcome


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


def _without_wind(sim: Simulation, runs: list[int], n_records: int) -> dict[int, np.ndarray]:
    """Per run, its disturbance d (time, agent, disturbance) at the record instants with the wind switched off.

    The damage draws are unchanged. One DisturbanceModel for the whole batch:
    run r draws from its own streams (seed, r), so the values are those of a
    model reset for r alone.
    """
    model = DisturbanceModel(sim.disturbances.n_disturbances, sim.disturbances.damage, None)
    model.reset(sim.seed, np.asarray(runs, dtype=np.int64), sim.topology.n_agents)
    times = np.arange(n_records) * sim.record_every * sim.dt  # the simulator's step start times
    d, _ = model.values(times)
    return {r: d[:, k] for k, r in enumerate(runs)}


def _chunk_metrics(chunk: xr.Dataset, calm: dict[int, np.ndarray], task: BatchTask,
                   errors: dict[int, Exception]) -> dict[int, dict[str, np.ndarray]]:
    """Kept metrics of every run of ``chunk`` (name -> value); a run whose metrics fail goes to ``errors``.

    The arrays are taken out of the Dataset once for all its runs: selecting
    each run as a Dataset of its own costs more than its metrics.
    """
    onset = chunk["fault_onset"]  # the scenario's, the same for every run (expand_dims gives it a run axis)
    t, onsets = chunk["time"].values, (onset.isel(run=0) if "run" in onset.dims else onset).values
    f, f_hat = (chunk[name].transpose("run", "time", ...).values for name in ("f", "f_hat"))
    d = chunk["d"].transpose("run", "time", ...).values if task.metrics.disturbance_ratio else None
    agents, faults = chunk["agent"].values.tolist(), chunk["fault"].values.tolist()
    out = {}
    for k, run in enumerate(chunk["run"].values.tolist()):
        try:
            out[run] = _run_metrics(t, f[k], f_hat[k], onsets, None if d is None else d[k], calm.get(run), agents,
                                    faults, task)
        except Exception as exc:
            errors[run] = exc
    return out


def _run_metrics(t, f, f_hat, onsets, d, calm, agents, faults, task: BatchTask) -> dict[str, np.ndarray]:
    """Kept metrics of one run from its arrays: name -> array (agent, fault) or scalar; ``calm``: d without wind.

    ``d`` (None when no disturbance ratio is kept): the run's disturbance at the record instants.
    """
    config = task.metrics
    per_agent = fault_metrics_of_arrays(t, f, f_hat, onsets, agents, faults, settle=config.settle,
                                        tolerance_fraction=config.tolerance_fraction)
    kept = config.agents or agents
    out = {name: np.array([[per_agent[a][fault][name] for fault in faults] for a in kept]) for name in config.fault}
    if config.disturbance_ratio:
        ratios = dict.fromkeys(RATIO_VARIABLES, np.nan)
        if calm is not None:
            ratios = disturbance_ratio_of_arrays(t, calm, d)
        out.update({variable: np.float64(ratios[key]) for key, variable in RATIO_VARIABLES.items()})
    return out


def _trajectories(ds: xr.Dataset, config: TrajectorySection, agents: list[str]) -> dict[str, xr.DataArray]:
    step = int(round(config.every / float(ds.attrs["record_dt"])))
    kept = ds.sel(agent=agents).isel(time=slice(None, None, max(step, 1))).rename(time="traj_time")
    return {f"traj_{name}": kept[name] for name in config.variables if name in kept}


def run_batch(task: BatchTask) -> xr.Dataset:
    """Simulate the batch and return its per-run metrics, errors and trajectories (see module docstring)."""
    runs = np.asarray(task.runs, dtype=np.int64)
    errors: dict[int, Exception] = {}
    chunks: list[xr.Dataset] = []
    try:
        sim = _simulation(task)
    except Exception as exc:
        errors = {int(r): exc for r in runs}
    else:
        chunks, errors = _simulate(sim, runs, recorded_variables(task.metrics, task.trajectories))
    simulated = [run for chunk in chunks for run in chunk["run"].values.tolist()]
    calm: dict[int, np.ndarray] = {}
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
    variables = {
        "status": ("run", np.array([int(r in errors) for r in runs], dtype=np.int8),
                   {"long_name": "run status", "flag_values": np.array([0, 1, 2], dtype=np.int8),
                    "flag_meanings": "ok failed missing"}),
        "error_type": ("run", np.array([type(errors[r]).__name__ if r in errors else "" for r in runs], dtype=object)),
        "error_message": ("run", np.array([str(errors[r]) if r in errors else "" for r in runs], dtype=object)),
    }
    ds = xr.Dataset(variables, coords={"run": runs})
    if per_run:
        sample = chunks[0]
        agents = task.metrics.agents or list(sample["agent"].values)
        names = next(iter(per_run.values()))
        for name, value in names.items():
            shape = (runs.size,) + np.shape(value)
            data = np.full(shape, np.nan)
            for k, r in enumerate(runs):
                if r in per_run:
                    data[k] = per_run[r][name]
            dims = ("run",) if np.ndim(value) == 0 else ("run", "agent", "fault")
            ds[name] = (dims, data)
        ds = ds.assign_coords(agent=agents, fault=list(sample["fault"].values))
        if task.trajectories.keep:
            ds = ds.merge(_batch_trajectories(runs, chunks, set(per_run), task.trajectories, agents))
    ds.attrs.update({"point": task.point, "fingerprint": task.fingerprint})
    return ds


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
        out[name] = xr.DataArray(data[name], dims=("run",) + dims, coords={d: template[d].values for d in dims},
                                 attrs=template.attrs)
    return xr.Dataset(out, coords={"run": runs})
