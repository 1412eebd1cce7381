"""Expanding a campaign into sweep points, runs and batches.

Sweep points
    The grid parameters (``values``) are crossed in file order (the last
    varies fastest), and every grid point is crossed with ``sampling.points``
    random draws of the random parameters. Each point's scenario is the base
    scenario's ``model_dump()`` with the swept fields replaced by dotted path
    (``"disturbances.wind.static_max_range"``, ``"faults[1].amplitude"``) and
    validated again by :func:`~wingwatch.scenario.parse_scenario`, so an
    override is checked exactly as if it were written in the scenario file.
    What only the simulator can check (``simulation.dt`` dividing the
    record step, design options, the initial state's shape, ...) is checked by
    :func:`check_points`, which builds each point's simulation.

Runs and random numbers
    Every point has the runs ``first_run .. first_run + runs - 1``. Run r
    draws from the streams keyed by (seed, r, component)
    (:func:`~wingwatch.signals.component_rng`). With
    ``common_random_numbers = true`` (the default) every point has the same
    seed, so run r of one point sees the same damage and wind draws as run r
    of another: differences between points are then not masked by sampling
    noise, and paired quantities (the disturbance ratio with and without
    wind) compare the same draws. With ``false`` point p uses a seed derived
    from (seed, p), independent of the other points.

Batches
    Runs of one point with consecutive indices form a batch: one vectorised
    :meth:`~wingwatch.simulate.Simulation.run` call.

Example
-------
>>> from wingwatch.campaign.config import parse_campaign
>>> plan = plan_campaign(parse_campaign({"scenario": "paper_wind", "runs": 5,
...     "sweep": [{"path": "disturbances.wind.enabled", "name": "wind", "values": [False, True]}]}))
>>> [p.label for p in plan.points]
['wind=False', 'wind=True']
>>> [(b.point, b.runs.tolist()) for b in plan.batches(batch_size=3)]
[(0, [0, 1, 2]), (0, [3, 4]), (1, [0, 1, 2]), (1, [3, 4])]
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Collection, Iterable

import numpy as np
import xarray as xr
from pydantic import BaseModel

from wingwatch.campaign.config import (PATH_STEP, Campaign, CampaignFile, SweepParameter, path_problem,
                                       recorded_variables)
from wingwatch.errors import (DesignError, ScenarioError, SimulationError, WingwatchError, WingwatchWarning,
                              caller_stacklevel)
from wingwatch.estimator import PerModeNormWarning
from wingwatch.metrics import late_windows
from wingwatch.provenance import setup_dataset
from wingwatch.sections import field_type, table_fields, table_model, unknown_key_message
from wingwatch.scenario import (RENAMED_FAULT_KEYS, RenamedKeyWarning, Scenario, UnusedSettingWarning,
                                parse_scenario)
from wingwatch.simulate import (STABILITY_CHECK_LIMIT, Simulation, equivalent_fault_recorded, record_bytes,
                               record_count, recorded_channel_counts)
from wingwatch.timing import ShortRunWarning
from wingwatch.tomlfiles import naming_file

__all__ = ["SweepPoint", "Batch", "CampaignPlan", "plan_campaign", "check_points", "point_setup", "built_setups",
           "FailingPointWarning", "RepeatedDrawWarning", "CONVERGENCE_FLAGS", "CONVERGENCE_ATTRS",
           "simulate_first_step", "check_batch_size", "set_field", "parse_path", "json_value"]

#: Bytes of recorded trajectories one batch may hold (the default batch size keeps within it).
BATCH_RECORD_BUDGET = 256 * 2**20
#: Most runs in a batch by default: a crash loses at most this many per worker, and progress is reported per batch.
MAX_BATCH_RUNS = 200

def parse_path(path: str) -> list[str | int]:
    """Split ``"faults[1].amplitude"`` into ``["faults", 1, "amplitude"]``."""
    problem = path_problem(path)
    if problem:
        raise ScenarioError(problem)
    return [name if name else int(index) for name, index in PATH_STEP.findall(path)]


def set_field(data: dict, path: str, value: Any) -> dict:
    """A copy of the scenario dict ``data`` with the field at ``path`` set to ``value``.

    The path is read against the scenario's schema (the pydantic models of
    :mod:`wingwatch.scenario`, and :class:`~wingwatch.flight.config.FlightConfig`
    for the ``[flight]`` table the scenario keeps as written): a table the
    scenario does not write (``None``, or a key its ``[flight]`` table leaves
    out) is created empty, so that the validation fills in its defaults
    (``disturbances.wind.enabled`` on a scenario without a wind table,
    ``flight.collision.r_min`` without ``[flight.collision]``), and an array
    the scenario leaves at its default is that default
    (``flight.ground_station[0]``). Raises ScenarioError naming the first path
    component the schema does not have, the last one too, with the keys it
    has and the closest of them (:func:`~wingwatch.sections.unknown_key_message`);
    a fault entry's are those of its kind.
    Setting explicit model matrices or a graph replaces a preset
    (``model.A``, ``topology.edges``, ``topology.family``, ... clear ``model.preset`` /
    ``topology.preset``), since a scenario may not give both.
    """
    out = copy.deepcopy(data)
    head = parse_path(path)[:2]
    explicit = {"model": set("ABCEF"), "topology": {"family", "edges", "adjacency", "n_agents"}}
    if len(head) == 2 and head[0] in explicit and head[1] in explicit[head[0]] and isinstance(out.get(head[0]), dict):
        out[head[0]]["preset"] = None
    node: Any = out
    schema: Any = Scenario
    parts = parse_path(path)
    for depth, key in enumerate(parts):
        where = path if depth == len(parts) - 1 else _join(parts[:depth + 1])
        last = depth == len(parts) - 1
        if isinstance(key, int):
            if not isinstance(node, list):
                raise ScenarioError(f"{where}: {_join(parts[:depth]) or 'scenario'} is not a list")
            if not 0 <= key < len(node):
                entries = f"{len(node)} entries (0..{len(node) - 1})" if node else "no entries"
                raise ScenarioError(f"{where}: {_join(parts[:depth])} has {entries}")
        elif not isinstance(node, dict):
            raise ScenarioError(f"{where}: {_join(parts[:depth])} is not a table")
        if last:
            name = _current_name(node, key, where) if isinstance(key, str) else key
            if isinstance(name, str):
                _check_field(_node_model(schema, node), name, where)
            node[name] = value
            break
        if isinstance(key, str) and node.get(key) is None:
            node[key] = _absent_value(schema, node, key, parts, depth, path, explicit)
        if isinstance(node[key], tuple):  # model_dump() gives a tuple-typed field (a pair, a matrix row) as a tuple
            node[key] = list(node[key])
        node, schema = node[key], _field_annotation(schema, key)
    return out


def _absent_value(schema: Any, table: dict, key: str, parts: list[str | int], depth: int, path: str,
                  explicit: dict[str, set[str]]) -> dict | list:
    """What :func:`set_field` puts at the field ``key`` of ``table`` (typed ``schema``) that the scenario leaves
    out (absent, or None), so as to set ``path`` inside it: an empty table (its defaults filled in by the
    validation), or the field's default array (a copy, as a list).

    Raises ScenarioError when the schema has no such field (naming its fields; the table's keys where the schema
    does not say, in a fault entry), and when the field has no entries to set: a matrix or list left to a preset
    (``model.A[0][0]`` on the paper's model) or to its default None.
    """
    where = _join(parts[:depth + 1])
    model = _node_model(schema, table)
    known = model is not None and key in model.model_fields
    if model is None and key not in table:  # a None the schema does not type is a table
        raise ScenarioError(f"{where}: {unknown_key_message(key, list(map(str, table)))}")
    _check_field(model, key, where)
    if not isinstance(parts[depth + 1], int):
        return {}
    default = model.model_fields[key].get_default(call_default_factory=True) if known else None
    if isinstance(default, (list, tuple)):
        return copy.deepcopy(list(default))
    provided = " (its preset provides it)" if parts[0] in explicit else ""
    given = "the model's A, B, C, E and F" if parts[0] == "model" else where
    raise ScenarioError(f"{path}: the scenario gives no {where}{provided}, so it has no entries to "
                        f"set; give {given} in the scenario, or sweep the whole {where}")


def _check_field(model: type[BaseModel] | None, key: str, where: str) -> None:
    """Refuse (ScenarioError at ``where``, with the keys of the table and the closest) a ``key`` that the table
    ``model`` does not have; any key where the schema does not say (None: a table of any keys, the design
    options)."""
    if model is not None and key not in model.model_fields:
        raise ScenarioError(f"{where}: {unknown_key_message(key, table_fields(model))}")


def _node_model(schema: Any, node: Any) -> type[BaseModel] | None:
    """The model of the table ``node`` typed ``schema``: the table's, or, of a union of tables (a fault entry),
    the member of the ``kind`` it gives; None where the schema does not say."""
    kind = node.get("kind") if isinstance(node, dict) else None
    return table_model(schema) or (table_model(schema, tag=kind) if isinstance(kind, str) else None)


def _raw_tables() -> dict[tuple[type, str], type]:
    """The scenario's tables kept as written (a dict) and validated by a model of their own: (model, field) ->
    that model."""
    from wingwatch.flight.config import FlightConfig

    return {(Scenario, "flight"): FlightConfig}


def _field_annotation(annotation: Any, key: str | int) -> Any:
    """The type of the field ``key`` (a name, or an entry's index) of a value typed ``annotation``
    (:func:`~wingwatch.sections.field_type`), a table kept as written typed by its own model; None where the
    schema does not say (a fault entry, whose kind decides its fields)."""
    return _raw_tables().get((table_model(annotation), key)) or field_type(annotation, key)


def _current_name(node: dict, key: str, where: str) -> str:
    """``key`` of the table ``node``, or its new name when it is a renamed key of a fault (warned of).

    A sweep of ``faults[k].rate`` would otherwise add the old key beside the
    scenario's ``rate_constant``, which the scenario refuses as given twice.
    """
    new = _new_name(node, key)
    if new is None:
        return key
    warnings.warn(f"{where}: {key} is now called {new}; the sweep sets {new} (rename the path in the campaign "
                  "file)", RenamedKeyWarning, stacklevel=caller_stacklevel())
    return new


def _new_name(node: Any, key: str | int) -> str | None:
    """The new name of ``key`` in the table ``node`` when it is a fault's renamed key it does not hold, else None."""
    if not isinstance(node, dict) or not isinstance(key, str) or key in node:
        return None
    kind = node.get("kind")
    return RENAMED_FAULT_KEYS.get(kind, {}).get(key) if isinstance(kind, str) else None


def _target(data: dict, path: str) -> str:
    """The field a sweep of ``path`` sets in the scenario dict ``data`` (a renamed key's new name)."""
    parts, node = parse_path(path), data
    for key in parts[:-1]:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            return path  # set_field names what is missing
    new = _new_name(node, parts[-1])
    return path if new is None else _join([*parts[:-1], new])


def _join(parts: list[str | int]) -> str:
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


@dataclass(frozen=True)
class SweepPoint:
    """One combination of swept values and its validated scenario.

    ``fingerprint`` hashes everything that determines the point's results
    (scenario, seed, metrics and trajectory settings in their canonical form:
    :func:`result_settings`); resuming checks it.
    """

    index: int
    label: str
    values: dict[str, Any]
    scenario: Scenario
    fingerprint: str

    @property
    def has_wind(self) -> bool:
        """True if the point's scenario has an enabled wind model."""
        wind = self.scenario.disturbances.wind
        return wind is not None and wind.enabled


@dataclass(frozen=True)
class Batch:
    """Consecutive runs of one sweep point, simulated by one vectorised call."""

    point: int
    runs: np.ndarray

    @property
    def key(self) -> str:
        """File stem of the batch's results, unique within a campaign."""
        return f"p{self.point:04d}_r{int(self.runs[0]):07d}-{int(self.runs[-1]):07d}"


@dataclass(frozen=True)
class CampaignPlan:
    """Sweep points and runs of a campaign."""

    campaign: Campaign
    points: tuple[SweepPoint, ...]
    run_indices: np.ndarray

    @property
    def n_runs(self) -> int:
        """Total number of runs (points x runs per point)."""
        return len(self.points) * self.run_indices.size

    def default_batch_size(self, n_workers: int, runs_to_do: int | None = None) -> int:
        """Runs per batch: at most ``MAX_BATCH_RUNS``, at least 4 batches per worker (balance), within memory.

        The balance is of ``runs_to_do`` (default: every run of the
        campaign), the runs still without results on resume: one point left
        with 200 runs makes 8 batches of 25 on two workers, not one of 200.

        Large batches pay the simulator's per-block work (Python, about 1 ms a
        block) once for many runs, which matters most when a supervisor cuts
        the blocks short (the health monitor: every 0.1 s). The memory bound: a
        batch's recorded trajectories (:meth:`record_bytes_per_run` of the most
        demanding point, times the runs) stay within ``BATCH_RECORD_BUDGET``.
        The simulator's other buffers do not grow with the runs of a batch
        (``wingwatch.simulate.BLOCK_ELEMENT_BUDGET`` bounds them).
        """
        runs = self.n_runs if runs_to_do is None else runs_to_do
        per_worker = -(-runs // (4 * max(1, n_workers)))
        within_memory = BATCH_RECORD_BUDGET // max([1] + [self._record_bytes_or_zero(p) for p in self.points])
        return int(max(1, min(MAX_BATCH_RUNS, per_worker, within_memory, self.run_indices.size)))

    def _record_bytes_or_zero(self, point: SweepPoint) -> int:
        try:
            return self.record_bytes_per_run(point)
        except Exception:  # noqa: BLE001 - a point that cannot be built is check_points's to report
            return 0

    def record_bytes_per_run(self, point: SweepPoint) -> int:
        """Bytes of float64 trajectories one run of ``point`` records in a batch (records x agents x channels).

        The variables are :func:`~wingwatch.campaign.config.recorded_variables`,
        counted by the simulator's own rule (:func:`~wingwatch.simulate.recorded_channel_counts`,
        :func:`~wingwatch.simulate.record_bytes`: what ``Simulation.memory_estimate``
        counts) without building the point's simulation (its gains, its
        threshold); with a disturbance ratio to compute, the same run's
        disturbance without wind is drawn at the same instants.
        """
        scenario = point.scenario
        model, n_agents = scenario.build_model(), scenario.build_topology().n_agents
        config = self.campaign.config
        names = recorded_variables(config.metrics, config.trajectories)
        simulation = scenario.simulation
        equivalent = equivalent_fault_recorded(model, simulation.estimator_input,
                                               any(entry.enabled for entry in scenario.actuator_failures))
        channels = recorded_channel_counts(model, names, equivalent, point.has_wind)  # no control-source extras
        if config.metrics.disturbance_ratio and point.has_wind:
            channels["d without wind"] = model.n_disturbances
        records = record_count(simulation.duration, simulation.dt, simulation.record_dt)
        return sum(record_bytes(channels, records, 1, n_agents).values())

    def batches(self, batch_size: int, done: dict[int, set[int]] | None = None) -> list[Batch]:
        """Batches of the runs not in ``done`` (point index -> finished run indices)."""
        check_batch_size(batch_size)
        out = []
        for point in self.points:
            finished = (done or {}).get(point.index, set())
            missing = [r for r in self.run_indices.tolist() if r not in finished]
            for _, group in itertools.groupby(enumerate(missing), key=lambda item: item[1] - item[0]):
                consecutive = np.array([r for _, r in group], dtype=np.int64)
                for start in range(0, consecutive.size, batch_size):
                    out.append(Batch(point.index, consecutive[start:start + batch_size]))
        return out


def check_batch_size(batch_size: int) -> None:
    """Refuse a batch size below one (ScenarioError)."""
    if batch_size < 1:
        raise ScenarioError(f"batch size must be >= 1, got {batch_size}")


def simulate_first_step(scenario: Scenario) -> Simulation:
    """Build ``scenario``'s simulation and simulate two runs of it for one record step (raises what they raise).

    Returns the simulation built.
    """
    sim = scenario.build()
    _simulate_first_step_of(sim)
    return sim


def _simulate_first_step_of(sim: Simulation) -> None:
    """Simulate two runs of ``sim`` for one record step and one step dt (raises what they raise): a run must be
    longer than its record step (:func:`~wingwatch.simulate.check_record_period`)."""
    dataclasses.replace(sim, duration=sim.record_dt + sim.dt).run(2)


def point_message(plan: CampaignPlan, point: int, message: str) -> str:
    """The text of a warning raised for sweep point ``point``: naming the point when the campaign has several.

    The points' checks and the batches' records (in the campaign's report)
    name them the same way, so that a warning the check showed is known again
    after the batches.

    Parameters
    ----------
    plan : CampaignPlan
        The campaign's plan.
    point : int
        Index of the sweep point.
    message : str
        The warning's message.
    """
    return message if len(plan.points) < 2 else f"sweep point {plan.points[point].label}: {message}"


class FailingPointWarning(WingwatchWarning):
    """Every run of a sweep point will be recorded as failed: what the study finds there (an infeasible design, a
    random draw that cannot be simulated); the campaign goes on with the other points."""


def check_points(plan: CampaignPlan, points: Iterable[SweepPoint] | None = None,
                 setups_for: Collection[int] = ()) -> dict[int, xr.Dataset]:
    """Refuse a sweep point (``points``, default all) that is not a valid simulation; warn of one whose runs will fail.

    Each point's simulation is built and simulated for one record step
    (:func:`simulate_first_step`), as its batches would begin, so that a
    grid point no batch could run (``simulation.dt`` not dividing the record
    step, an unknown design option, a ragged initial state: a mistake in the
    campaign file) is refused before anything runs instead of having all its
    runs recorded as failed. A point where a fault metrics' window
    (t >= onset + ``metrics.settle``) starts after its last record is warned
    of (:class:`~wingwatch.timing.ShortRunWarning`): that channel's metrics
    are NaN, the others' are computed. What the study finds is not refused: a design
    that is infeasible at a point (:class:`~wingwatch.errors.DesignError`),
    runs that diverge (:class:`~wingwatch.errors.SimulationError`), and a
    point of random draws (``uniform``, ...) that cannot be simulated (an
    error system that is not Hurwitz at the mu drawn: the file cannot drop
    one draw) are the point's results, recorded with their error as every
    failed run is; a :class:`FailingPointWarning` names each such point and
    its error. With random axes the rule is by the grid's values: when
    every draw at some grid values cannot be simulated, those values are
    the cause (the file can drop them), and the campaign is refused, naming
    them; without a grid, when every draw fails (the ranges are the cause).
    About 0.02-0.1 s a point, 0.5 s for gains designed by the LMI (and 1-2 s
    to load the compiled kernels, at the first).

    Parameters
    ----------
    plan : CampaignPlan
        The campaign's plan.
    points : iterable of SweepPoint, optional
        The points to check (default: all of ``plan``'s; on resume, those
        with runs still to do).
    setups_for : collection of int
        Indices of the points whose set-ups to return: those the campaign's
        store will write (a point whose ``points/pNNNN_setup.nc`` exists
        needs none, and ``wingwatch campaign check`` writes nothing).

    Returns
    -------
    dict of int to xarray.Dataset
        By index, for each checked point of ``setups_for`` whose simulation
        could be built, its set-up (:func:`point_setup`: its model, gains
        designed here and starting graph), for the campaign's store to keep;
        a point whose design is infeasible has none.

    Raises
    ------
    ScenarioError
        Naming the campaign file (:attr:`~wingwatch.campaign.config.Campaign.source`, when it has one), the
        first such point's label (or grid values) and its error.
    """
    with naming_file(plan.campaign.source):  # as plan_campaign's errors
        sweep = plan.campaign.config.sweep
        random_draws = any(parameter.is_random for parameter in sweep)
        grid = [parameter.name for parameter in sweep if not parameter.is_random]
        failing, refused = [], {}  # (point, error) whose runs will fail; grid values -> [(point, refusal)]
        checked: dict[tuple, int] = {}
        setups: dict[int, xr.Dataset] = {}
        for point in plan.points if points is None else points:
            key = tuple(json.dumps(point.values[name], sort_keys=True) for name in grid)
            checked[key] = checked.get(key, 0) + 1
            sim, failure, refusal = _first_step_outcome(plan, point)
            if sim is not None and point.index in setups_for:
                setups[point.index] = point_setup(sim)
            if refusal is not None and not random_draws:
                raise ScenarioError(refusal) from None
            if refusal is not None:
                refused.setdefault(key, []).append((point, refusal))
            if failure is not None:
                failing.append((point, failure))
        _refuse_grid_values_no_draw_simulates(refused, checked, grid)
    for point, failure in failing:
        warnings.warn(f"sweep point {point.label}: every run will be recorded as failed with {failure}",
                      FailingPointWarning, stacklevel=caller_stacklevel())
    return setups


def _refuse_grid_values_no_draw_simulates(refused: dict[tuple, list], checked: dict[tuple, int],
                                          grid: list[str]) -> None:
    """Refuse (ScenarioError) the first grid values (``refused``: JSON of the ``grid`` parameters' values ->
    [(point, refusal)]) at which every random draw (``checked``: their number of points) cannot be simulated:
    they are the cause (the file can drop them); without a grid, the random ranges are."""
    for key, refusals in refused.items():
        if len(refusals) == checked[key]:
            where = (f"at {', '.join(f'{name} = {json.loads(value)}' for name, value in zip(grid, key))}, "
                     if grid else "")
            raise ScenarioError(f"{where}every random draw of the sweep cannot be simulated ({refusals[0][1]}): "
                                + ("drop these values from the sweep, or change the random ranges" if grid else
                                   "change the random ranges"))


#: The values of a sweep point's ``estimates_converge`` (its set-up's attribute, the results' coordinate) for
#: :attr:`~wingwatch.simulate.Simulation.estimates_converge`: 1 yes, 0 no (its estimates diverge), -1 unknown.
CONVERGENCE_FLAGS = {True: 1, False: 0, None: -1}

#: The attributes of the results' coordinate ``estimates_converge``.
CONVERGENCE_ATTRS = {"long_name": "the estimation error of the point's starting graph decays as simulated (eq. 14 "
                                  "Hurwitz, its sampling at dt stable, and no open-loop unstable plant whose "
                                  "round-off swamps the estimates within the run)",
                     "flag_values": np.array(sorted(CONVERGENCE_FLAGS.values()), dtype=np.int8),
                     "flag_meanings": "unknown diverge converge"}


#: The unit of the H-infinity norms of :data:`DESIGN_FACTS`: a gain from d (and df/dt) to e_f, not dimensionless
#: ("1") unless the fault and disturbance channels share a unit, which the paper's do not (m/s against none).
_NORM_UNITS = ("in model units: a gain from d (disturbance_units; for certified_gamma, d and df/dt) to the fault "
               "estimation error e_f (fault_units)")

#: The design results of a sweep point that its set-up holds as attributes and the results and summary.nc carry
#: as coordinates on ``point`` (summary.csv as columns): name -> the coordinate's attributes. NaN where not known.
DESIGN_FACTS = {
    "gamma_d": {"long_name": "H-infinity norm d -> e_f of the point's estimation error system on its starting graph "
                             "(eq. 14; the worst mode's, or the stacked formation's on a directed graph of up to 24 "
                             "UAVs), as the health threshold uses it; inf where not Hurwitz, NaN for a graph of "
                             "more than 500 UAVs (not computed)", "comment": _NORM_UNITS},
    "certified_gamma": {"long_name": "the design's certified bound gamma on the H-infinity norm w -> e_f, w = [d; "
                                     "df/dt] (gains = \"design\", or a design file that holds it); NaN otherwise",
                        "comment": _NORM_UNITS},
}


def design_facts(sim: Simulation) -> dict[str, float]:
    """The :data:`DESIGN_FACTS` of the simulation ``sim``: its gains' gamma_d on its starting graph, and the
    certified gamma of the design that certifies them (the gain guard's certificate), NaN where none does."""
    gamma_d = math.nan
    if sim.topology.n_agents <= STABILITY_CHECK_LIMIT:  # the graphs whose convergence is checked, at that cost
        errors = sim.error_systems(sim.estimator, sim.topology)[0]
        with warnings.catch_warnings():  # the long_name says which norm it is
            warnings.simplefilter("ignore", PerModeNormWarning)
            gamma_d = (errors.hinf_norm(inputs=slice(0, sim.estimator.model.n_disturbances))
                       if errors.is_hurwitz() else math.inf)
    certificate = sim.gain_guard.certificate
    certified = getattr(certificate, "gamma", None) if certificate is not None and \
        certificate.gains is sim.estimator.gains else None
    return {"gamma_d": float(gamma_d), "certified_gamma": math.nan if certified is None else float(certified)}


def point_setup(sim: Simulation) -> xr.Dataset:
    """The set-up of a sweep point's simulation ``sim``, as its campaign stores it: model, gains, starting graph.

    :func:`~wingwatch.provenance.setup_dataset` of the gains ``sim`` holds
    (designed in this process for ``gains = "design"``), with the attribute
    ``estimates_converge`` (:data:`CONVERGENCE_FLAGS` of
    :attr:`~wingwatch.simulate.Simulation.estimates_converge`): a point
    whose estimates diverge is recorded as such, though its runs, which
    may not overflow, succeed; and the attributes of :func:`design_facts`:
    ``gamma_d`` (the gains' H-infinity norm d -> e_f) and ``certified_gamma``
    (the design's, NaN for gains not designed).
    """
    setup = setup_dataset(sim.estimator.model, sim.estimator.gains, sim.topology)
    return setup.assign_attrs(estimates_converge=CONVERGENCE_FLAGS[sim.estimates_converge], **design_facts(sim))


def built_setups(points: Iterable[SweepPoint]) -> dict[int, xr.Dataset]:
    """By index, the set-up (:func:`point_setup`) of each of ``points`` whose simulation can be built, silently.

    For the points that need no check (their runs are all done, on resume)
    but have no set-up file: one written by earlier code. Building a point
    again shows nothing (its warnings were shown when it ran), and a point
    that cannot be built (an infeasible design) gets none, as in
    :func:`check_points`: its runs' error says why.
    """
    setups = {}
    for point in points:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                sim = point.scenario.build()
            except Exception:  # noqa: BLE001 - its stored runs hold the error
                continue
        setups[point.index] = point_setup(sim)
    return setups


def _first_step_outcome(plan: CampaignPlan, point: SweepPoint
                        ) -> tuple[Simulation | None, str | None, str | None]:
    """Simulate a point's first record step: (its simulation, None if it cannot be built; why its runs will fail,
    or None; why the file is wrong, or None).

    The point's warnings are shown again, naming it, and a fault metrics'
    window after the last record is warned of (:func:`_warn_of_late_windows`).
    An infeasible design or a run that diverges is the point's outcome (its
    runs are recorded as failed); any other error makes the point one no
    batch can run.
    """
    failure = sim = None
    with warnings.catch_warnings(record=True) as caught:  # shown again below, naming the point
        warnings.simplefilter("always")
        try:
            sim = point.scenario.build()
            _simulate_first_step_of(sim)
        except Exception as exc:  # noqa: BLE001 - whatever the simulator raises, named with the point
            failure = exc
    for category, message in dict.fromkeys((w.category, str(w.message)) for w in caught):
        warnings.warn(point_message(plan, point.index, message), category, stacklevel=caller_stacklevel())
    if failure is not None:
        text = f"{type(failure).__name__}: {failure}"
        if isinstance(failure, (DesignError, SimulationError)):
            return sim, text, None
        reason = str(failure) if isinstance(failure, WingwatchError) else text
        return sim, text, f"sweep point {point.label} cannot be simulated: {reason}"
    _warn_of_late_windows(plan, point, sim)
    return sim, None, None


def _warn_of_late_windows(plan: CampaignPlan, point: SweepPoint, sim: Simulation) -> None:
    """Warn (ShortRunWarning) of fault metrics' windows, t >= onset + settle (settle for a channel without a
    fault), that begin after the point's last record: those channels' metrics are NaN in every run, the other
    channels' are computed (:func:`~wingwatch.metrics.late_windows`). Only the kept agents' (``metrics.agents``)
    are: the others' metrics are not stored."""
    metrics = plan.campaign.config.metrics
    if not metrics.fault:
        return
    labels = list(sim.topology.labels)
    kept = metrics.kept_positions(labels)
    late = late_windows(sim.fault_onsets()[kept], metrics.settle, sim.last_record_time(),
                        np.asarray(labels)[kept].tolist(), "metrics.settle")
    if late:
        warnings.warn(point_message(plan, point.index, late), ShortRunWarning, stacklevel=caller_stacklevel())


def _check_detection(campaign: Campaign, point: SweepPoint) -> None:
    """``[metrics] detection`` is read from the health monitor's events: a point without one is refused, rather
    than every one of its runs recorded as failed."""
    kept, health = campaign.config.metrics.detection, point.scenario.health
    if kept and (health is None or not health.enabled):
        raise ScenarioError(f"sweep point {point.label}: metrics.detection keeps {', '.join(kept)}, read from the "
                            "health monitor's events, but the point's scenario runs none: set [health] enabled = "
                            "true in the scenario, or leave metrics.detection out")


def _check_trajectories(campaign: Campaign, point: SweepPoint) -> None:
    """Kept trajectories are sampled every ``trajectories.every`` s: a whole number of the point's record steps."""
    every, record_dt = campaign.config.trajectories.every, point.scenario.simulation.record_dt
    step = round(every / record_dt)
    if campaign.config.trajectories.keep and (step < 1 or abs(every / record_dt - step) > 1e-6):
        raise ScenarioError(f"trajectories.every = {every:g} s is not a multiple of the record step "
                            f"simulation.record_dt = {record_dt:g} s (at sweep point {point.label})")


def _draws(campaign: Campaign) -> list[dict[str, Any]]:
    """The random parameters' values, one dict per sampling point."""
    random_parameters = [p for p in campaign.config.sweep if p.is_random]
    if not random_parameters:
        return [{}]
    sampling = campaign.config.sampling
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(sampling.seed)))
    draws = []
    for _ in range(sampling.points):
        draw = {}
        for parameter in random_parameters:
            draw[parameter.name] = _draw(parameter, rng)
        draws.append(draw)
    return draws


def _draw(parameter: SweepParameter, rng: np.random.Generator) -> float | int:
    if parameter.uniform is not None:
        return float(rng.uniform(*parameter.uniform))
    if parameter.log_uniform is not None:
        low, high = np.log(parameter.log_uniform)
        return float(np.exp(rng.uniform(low, high)))
    return int(rng.integers(parameter.integers[0], parameter.integers[1], endpoint=True))


def _label(values: dict[str, Any]) -> str:
    if not values:
        return "base"
    return ", ".join(f"{name}={_format(value)}" for name, value in values.items())


def _format(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    return str(value)


def point_seed(base_seed: int, point_index: int, common_random_numbers: bool) -> int:
    """The seed of a sweep point: the base seed, or one derived from (base seed, point)."""
    if common_random_numbers:
        return int(base_seed)
    return int(np.random.SeedSequence([int(base_seed), int(point_index)]).generate_state(1, np.uint32)[0])


def _point_scenario(campaign: Campaign, values: dict[str, Any], index: int) -> Scenario:
    base = campaign.scenario
    data = base.model_dump()
    by_name = {p.name: p for p in campaign.config.sweep}
    targets: dict[str, str] = {}
    for name in values:
        target = _target(data, by_name[name].path)
        if target in targets:
            raise ScenarioError(f"sweep paths {targets[target]} and {by_name[name].path} both set {target} (an old "
                                "name and its new one): sweep it once")
        targets[target] = by_name[name].path
    for name, value in values.items():
        where = f"sweep[{campaign.config.sweep.index(by_name[name])}] ({by_name[name].path} = {_format(value)})"
        try:
            data = set_field(data, by_name[name].path, value)
        except ScenarioError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
    label = _label(values)
    data["simulation"]["record_agents"] = None  # the metrics cover every UAV, whichever the scenario records
    try:
        scenario = parse_scenario(data, source_text="", source_dir=base.source_dir)
    except ScenarioError as exc:
        raise ScenarioError(f"sweep point {label}: {exc}") from None
    seed = point_seed(scenario.seed, index, campaign.config.common_random_numbers)
    return scenario.with_overrides(seed=seed) if seed != scenario.seed else scenario


def result_settings(config: CampaignFile, scenario: Scenario) -> dict[str, dict]:
    """The ``[metrics]`` and ``[trajectories]`` settings of ``config`` in the form that decides what a run of
    ``scenario`` stores: equal forms, equal stored results.

    Defaults are filled in; ``metrics.fault`` and ``trajectories.variables``
    are sorted sets (their order orders only a batch file's variables);
    ``metrics.agents`` listing every agent of the point's graph in the
    graph's order is the default, all agents (another order orders the
    stored agents, and counts); ``hold`` and ``tolerance_fraction`` are left
    out without ``convergence_time``, the only metric that reads them, and
    ``settle`` without any fault metric; ``every`` and ``variables`` are left
    out when no trajectory is kept; ``metrics.detection`` is a sorted set, left out when empty.
    """
    metrics = _metrics_settings(config)
    metrics["fault"] = sorted(metrics["fault"])
    if metrics["agents"] is not None and metrics["agents"] == list(scenario.build_topology().labels):
        metrics["agents"] = None
    if "convergence_time" not in metrics["fault"]:
        del metrics["hold"], metrics["tolerance_fraction"]
    if not metrics["fault"]:
        del metrics["settle"]
    if "detection" in metrics:
        metrics["detection"] = sorted(metrics["detection"])
    trajectories = config.trajectories.model_dump(mode="json")
    trajectories["variables"] = sorted(set(trajectories["variables"]))
    return {"metrics": metrics, "trajectories": trajectories if trajectories["keep"] else {"keep": False}}


def written_settings(config: CampaignFile) -> dict[str, dict]:
    """The ``[metrics]`` and ``[trajectories]`` settings of ``config`` as written, with the defaults filled in."""
    return {"metrics": _metrics_settings(config), "trajectories": config.trajectories.model_dump(mode="json")}


def _metrics_settings(config: CampaignFile) -> dict:
    """``config``'s ``[metrics]`` with the defaults filled in, ``detection`` left out when empty: as the
    settings, and fingerprints, of campaigns from before detection metrics were."""
    metrics = config.metrics.model_dump(mode="json")
    if not metrics["detection"]:
        del metrics["detection"]
    return metrics


#: Scenario settings added after campaign directories began to be stored, as (table, key): left out of a sweep
#: point's fingerprint where they hold their default None, so that a directory written before them, whose points'
#: fingerprints could not hash them, resumes.
LATER_SETTINGS = (("simulation", "record_agents"),)


def fingerprint(scenario: Scenario, settings: dict[str, dict]) -> str:
    """A hash of what determines a sweep point's results: its scenario (and the directory its files are read
    from; :data:`LATER_SETTINGS` at their default left out) and the campaign's ``settings``
    (:func:`result_settings`; :func:`written_settings` for the points of a campaign directory written by earlier
    code, up to commit 6672003, whose fingerprints hashed the settings as written).
    """
    dumped = scenario.model_dump(mode="json")
    for table, key in LATER_SETTINGS:
        if isinstance(dumped.get(table), dict) and dumped[table].get(key, 0) is None:
            del dumped[table][key]
    content = {"scenario": dumped, "source_dir": scenario.source_dir, **settings}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def _check_agents(campaign: Campaign, point: SweepPoint) -> None:
    wanted = campaign.config.metrics.agents
    if wanted is None:
        return
    labels = list(point.scenario.build_topology().labels)
    unknown = [a for a in wanted if a not in labels]
    if unknown:
        raise ScenarioError(f"metrics.agents: unknown agent(s) {', '.join(unknown)} at sweep point {point.label}; "
                            f"agents are {', '.join(labels)}")


def plan_campaign(campaign: Campaign) -> CampaignPlan:
    """Expand the campaign into validated sweep points and run indices.

    Its errors (a sweep of a key the scenario does not have, a value of the
    wrong type, a point that is not a valid scenario) start with the campaign
    file's name (:attr:`~wingwatch.campaign.config.Campaign.source`), as
    those of reading the file do; a campaign built in Python has none.
    """
    with naming_file(campaign.source):
        points = _sweep_points(campaign)
    _warn_of_sweeps_without_effect(campaign, points)
    _warn_of_unused_settings(campaign, len(points))
    _warn_of_repeated_draws(points)
    config = campaign.config
    runs = config.first_run + np.arange(config.runs, dtype=np.int64)  # the last index is at most int64's largest
    return CampaignPlan(campaign, tuple(points), runs)


def _sweep_points(campaign: Campaign) -> list[SweepPoint]:
    """The campaign's sweep points, each validated (ScenarioError naming the sweep or the point otherwise): the
    grid crossed in file order, each grid point with every random draw."""
    config = campaign.config
    grid = [p for p in config.sweep if not p.is_random]
    fixed = {p.name for p in grid if len(p.values) == 1}  # overrides of the base scenario, left out of labels
    points = []
    for grid_values in itertools.product(*(p.values for p in grid)):
        for draw in _draws(campaign):
            values = {p.name: v for p, v in zip(grid, grid_values)} | draw
            ordered = {p.name: values[p.name] for p in config.sweep}
            scenario = _point_scenario(campaign, ordered, len(points))
            varying = {name: value for name, value in ordered.items() if name not in fixed}
            point = SweepPoint(len(points), _label(varying or ordered), ordered, scenario,
                               fingerprint(scenario, result_settings(config, scenario)))
            _check_agents(campaign, point)
            _check_trajectories(campaign, point)
            _check_detection(campaign, point)
            points.append(point)
    return points


class RepeatedDrawWarning(WingwatchWarning):
    """Random sampling drew the same values for two sweep points (``integers`` over a short range): they are one
    point, counted twice in the statistics across points."""


def _warn_of_repeated_draws(points: list[SweepPoint]) -> None:
    """Warn (:class:`RepeatedDrawWarning`) of sweep points whose values are the same (grid values are distinct,
    so only draws repeat)."""
    first: dict[str, int] = {}  # the values -> the index of the first point drawing them
    repeats = []
    for point in points:
        key = json.dumps({name: json_value(value) for name, value in point.values.items()}, sort_keys=True)
        if key in first:
            repeats.append(f"{point.label} (point {point.index}, as point {first[key]})")
        else:
            first[key] = point.index
    if repeats:
        warnings.warn(f"{len(repeats)} sweep point(s) repeat another's values: {', '.join(repeats[:5])}"
                      f"{' ...' if len(repeats) > 5 else ''}; the random draws repeat (an integers range shorter "
                      "than sampling.points?), so those points are counted twice in the statistics; widen the range "
                      "or draw fewer points", RepeatedDrawWarning, stacklevel=caller_stacklevel())


def json_value(value):
    """A swept value as JSON can hold it: numpy numbers as Python ones, a tuple (a matrix's row) as a list.

    For the manifest's points (:mod:`~wingwatch.campaign.store`) and the test of repeated draws.

    >>> json_value((np.int64(2), (np.float64(0.5), np.bool_(True)))), json_value("text")
    ([2, [0.5, True]], 'text')
    """
    if isinstance(value, tuple):
        return [json_value(v) for v in value]
    return value.item() if isinstance(value, np.generic) else value


@dataclass(frozen=True)
class _UnusedWhen:
    """Settings of a campaign table that nothing reads when ``unused(config)`` holds, why, and what to do."""

    section: str
    names: tuple[str, ...]
    unused: Callable[[CampaignFile], bool]
    reason: str
    remedy: str


#: The settings a campaign file may give that then change nothing: what :func:`result_settings` leaves out of
#: the results' fingerprint (hold, tolerance_fraction, settle, every, variables), and [sampling] without a random
#: axis. ``{points}`` in a reason is the number of sweep points.
_UNUSED_SETTINGS = (
    _UnusedWhen("sampling", ("points", "seed"), lambda config: not any(p.is_random for p in config.sweep),
                "no sweep parameter is random (uniform, log_uniform or integers), so nothing is sampled and the "
                "grid gives {points} sweep point(s)", "remove [sampling] or give an axis a random range"),
    _UnusedWhen("metrics", ("hold", "tolerance_fraction"),
                lambda config: "convergence_time" not in config.metrics.fault,
                "only convergence_time reads them, and metrics.fault does not keep it",
                "add convergence_time to metrics.fault, or remove them"),
    _UnusedWhen("metrics", ("settle",), lambda config: not config.metrics.fault,
                "only the fault metrics read it, and metrics.fault keeps none", "remove it"),
    _UnusedWhen("trajectories", ("every", "variables"), lambda config: not config.trajectories.keep,
                "trajectories.keep = false keeps no trajectory", "set keep = true to keep them, or remove them"),
)


def _warn_of_unused_settings(campaign: Campaign, n_points: int) -> None:
    """Warn (:class:`~wingwatch.scenario.UnusedSettingWarning`) of each group of settings the campaign file gives
    that nothing reads (:data:`_UNUSED_SETTINGS`): ``metrics.hold = 2.0 unused: only convergence_time reads
    them, ...``."""
    config = campaign.config
    for rule in _UNUSED_SETTINGS:
        section = getattr(config, rule.section)
        given = [name for name in rule.names if name in section.model_fields_set]
        if given and rule.unused(config):
            settings = ", ".join(f"{rule.section}.{name} = {getattr(section, name)}" for name in given)
            warnings.warn(f"{settings} unused: {rule.reason.format(points=n_points)}; {rule.remedy}",
                          UnusedSettingWarning, stacklevel=caller_stacklevel())


class IneffectiveSweepWarning(WingwatchWarning):
    """A swept setting cannot change anything the campaign keeps: every value gives the same results."""


#: The scenario settings a campaign sets its own way, whatever the scenario says, so that sweeping one changes
#: nothing: the setting -> what the campaign does instead, and what to do.
CAMPAIGN_SETTINGS = {
    "simulation.runs": ("a campaign runs the campaign file's runs at every point", "give runs in the campaign file"),
    "simulation.record": ("a campaign records what its metrics and kept trajectories read",
                          "choose the kept trajectories with [trajectories] variables"),
    "simulation.record_agents": ("a campaign records every UAV (its metrics cover the formation)",
                                 "choose the UAVs whose metrics are kept with [metrics] agents"),
}


def _warn_of_sweeps_without_effect(campaign: Campaign, points: list[SweepPoint]) -> None:
    """Warn (:class:`IneffectiveSweepWarning`) of each swept parameter whose values cannot change a kept result.

    A setting the campaign sets its own way (:data:`CAMPAIGN_SETTINGS`:
    ``simulation.runs``, ``record``, ``record_agents``) gives the same
    results at every value. So do ``[health]`` settings where no point's
    monitor accommodates and no detection metric is kept: a monitor that
    only watches leaves the simulation unchanged, so without
    ``metrics.detection`` its threshold, window or confirmation count cannot
    move a kept number. (``health.accommodate`` itself, or a swept fault, does.)
    And ``[flight]`` and ``[control]`` settings, which only shape the input u, where nothing kept depends on u
    (:func:`_input_only_reason`).
    """
    acting = any(point.scenario.health is not None and point.scenario.health.enabled and
                 point.scenario.health.accommodate for point in points)
    for parameter in campaign.config.sweep:
        if not (parameter.is_random or len(parameter.values) > 1):
            continue
        reason = (_campaign_setting_reason(parameter.path) or _watching_monitor_reason(campaign, parameter.path, acting)
                  or _input_only_reason(campaign, parameter.path, points))
        if reason:
            warnings.warn(f"sweep {parameter.name} ({parameter.path}): {reason}", IneffectiveSweepWarning,
                          stacklevel=caller_stacklevel())


def _campaign_setting_reason(path: str) -> str | None:
    """Why sweeping ``path`` changes nothing when it is (inside) a setting of :data:`CAMPAIGN_SETTINGS`, else None."""
    setting = _join(parse_path(path)[:2])
    if setting not in CAMPAIGN_SETTINGS:
        return None
    instead, remedy = CAMPAIGN_SETTINGS[setting]
    return (f"{instead}, whatever the scenario's {setting}, so every value gives the same results; {remedy}, "
            "and remove the sweep")


#: The kept trajectories that the control input u moves (the estimates, the errors and the residual do not).
INPUT_DEPENDENT_VARIABLES = ("x", "x_hat", "u", "u_cmd", "y")


def _input_only_reason(campaign: Campaign, path: str, points: list[SweepPoint]) -> str | None:
    """Why sweeping the ``[flight]`` or ``[control]`` setting ``path`` changes nothing kept, else None.

    Those settings shape the input u alone, and u cancels from the
    estimation error when the estimator is told the input the plant
    receives (docs/math.md): the fault estimates, the metrics and the
    detections are the same, to round-off, whatever u is, unless an
    actuator fails (the estimator is then told the command, and the
    difference acts on the error), collisions can make UAVs leave (where
    they meet depends on the flight), or trajectories that u moves are kept.
    """
    if parse_path(path)[0] not in ("flight", "control"):
        return None
    trajectories = campaign.config.trajectories
    moved = [name for name in INPUT_DEPENDENT_VARIABLES if trajectories.keep and name in trajectories.variables]
    if moved or any(point.scenario.actuator_failures or (point.scenario.collisions is not None and
                                                         point.scenario.collisions.enabled) for point in points):
        return None
    return ("it shapes only the control input u, and u cancels from the estimation error when the estimator is told "
            "the input the plant receives (docs/math.md): with no actuator failure and no collision handling at any "
            "point, and no trajectories of x, x_hat, u, u_cmd or y kept, every value gives the same results to "
            "round-off; add an actuator failure or [collisions] for the flight to act on the estimates, or keep "
            "those trajectories ([trajectories] variables) to see the flight itself")


def _watching_monitor_reason(campaign: Campaign, path: str, acting: bool) -> str | None:
    """Why sweeping the ``[health]`` setting ``path`` changes nothing when no point's monitor acts (``acting``)
    and no detection metric is kept, else None."""
    if campaign.config.metrics.detection or acting or not path.startswith("health.") or path == "health.accommodate":
        return None
    return ("the campaign keeps no detection metrics, and a health monitor that does not accommodate "
            "(health.accommodate = false at every point) leaves the simulation unchanged, so every value gives the "
            "same results; keep detection metrics ([metrics] detection = [...]) to study the monitor, or set "
            "health.accommodate = true to study its effect on the estimates")
