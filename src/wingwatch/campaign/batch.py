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
from dataclasses import dataclass

import numpy as np
import xarray as xr

from wingwatch.campaign.config import MetricsSection, TrajectorySection
from wingwatch.metrics import disturbance_ratio, fault_estimation_metrics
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


def _simulate(sim: Simulation, runs: np.ndarray) -> tuple[dict[int, xr.Dataset], dict[int, Exception]]:
    """Per-run results of a batch, isolating failing runs by re-running them one by one."""
    try:
        ds = sim.run(runs)
        if "run" not in ds.dims:
            ds = ds.expand_dims(run=runs)
        return {int(r): ds.sel(run=r) for r in runs}, {}
    except Exception as exc:
        if runs.size == 1:
            return {}, {int(runs[0]): exc}
    good, bad = {}, {}
    for r in runs:
        single_good, single_bad = _simulate(sim, np.array([r]))
        good.update(single_good)
        bad.update(single_bad)
    return good, bad


def _without_wind(sim: Simulation, runs: list[int], n_records: int) -> dict[int, xr.Dataset]:
    """Per run, its disturbance d at the record instants with the wind switched off (damage draws unchanged).

    One DisturbanceModel for the whole batch: run r draws from its own
    streams (seed, r), so the values are those of a model reset for r alone.
    """
    model = DisturbanceModel(sim.disturbances.n_disturbances, sim.disturbances.damage, None)
    model.reset(sim.seed, np.asarray(runs, dtype=np.int64), sim.topology.n_agents)
    times = np.arange(n_records) * sim.record_every * sim.dt  # the simulator's step start times
    d, _ = model.values(times)
    return {r: xr.Dataset({"d": (("time", "agent", "disturbance"), d[:, k])}, coords={"time": times})
            for k, r in enumerate(runs)}


def _run_metrics(sim: Simulation, ds: xr.Dataset, calm: xr.Dataset | None, task: BatchTask) -> dict[str, np.ndarray]:
    """Kept metrics of one run: name -> array (agent, fault) or scalar; ``calm``: its d without wind."""
    config = task.metrics
    per_agent = fault_estimation_metrics(ds[["f", "f_hat", "fault_onset"]], settle=config.settle,
                                         tolerance_fraction=config.tolerance_fraction)
    agents = config.agents or list(per_agent)
    faults = list(next(iter(per_agent.values())))
    out = {name: np.array([[per_agent[a][f][name] for f in faults] for a in agents]) for name in config.fault}
    if config.disturbance_ratio:
        ratios = dict.fromkeys(RATIO_VARIABLES, np.nan)
        if calm is not None:
            ratios = disturbance_ratio(calm, ds[["d"]])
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
    results: dict[int, xr.Dataset] = {}
    try:
        sim = _simulation(task)
    except Exception as exc:
        errors = {int(r): exc for r in runs}
    else:
        results, errors = _simulate(sim, runs)
    per_run: dict[int, dict] = {}
    calm: dict[int, xr.Dataset] = {}
    if results and task.metrics.disturbance_ratio and sim.disturbances.wind is not None:
        try:
            calm = _without_wind(sim, list(results), next(iter(results.values())).sizes["time"])
        except Exception as exc:  # recorded for every run, as a per-run metric failure would be
            errors.update(dict.fromkeys(results, exc))
            results = {}
    for r, ds in list(results.items()):
        try:
            per_run[r] = _run_metrics(sim, ds, calm.get(r), task)
        except Exception as exc:
            errors[r] = exc
            del results[r]
    return _assemble(task, runs, results, per_run, errors)


def _assemble(task, runs, results, per_run, errors) -> xr.Dataset:
    variables = {
        "status": ("run", np.array([int(r in errors) for r in runs], dtype=np.int8),
                   {"long_name": "run status", "flag_values": np.array([0, 1, 2], dtype=np.int8),
                    "flag_meanings": "ok failed missing"}),
        "error_type": ("run", np.array([type(errors[r]).__name__ if r in errors else "" for r in runs], dtype=object)),
        "error_message": ("run", np.array([str(errors[r]) if r in errors else "" for r in runs], dtype=object)),
    }
    ds = xr.Dataset(variables, coords={"run": runs})
    if per_run:
        sample = next(iter(results.values()))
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
            ds = ds.merge(_batch_trajectories(runs, results, task.trajectories, agents))
    ds.attrs.update({"point": task.point, "fingerprint": task.fingerprint})
    return ds


def _batch_trajectories(runs, results, config, agents) -> xr.Dataset:
    kept = {r: _trajectories(ds, config, agents) for r, ds in results.items()}
    template = next(iter(kept.values()))
    out = {}
    for name, array in template.items():
        data = np.full((runs.size,) + array.shape, np.nan)
        for k, r in enumerate(runs):
            if r in kept:
                data[k] = kept[r][name].values
        out[name] = xr.DataArray(data, dims=("run",) + array.dims,
                                 coords={d: array[d].values for d in array.dims}, attrs=array.attrs)
    return xr.Dataset(out, coords={"run": runs})
