"""Scenario files: a TOML description of a study, validated with pydantic.

A scenario names the model, the graph, the estimator gains, the faults, the
disturbances, the control source and the time grid. Every section can be
switched off (``enabled = false``) without deleting it. :func:`load_scenario`
reads and validates a file; :meth:`Scenario.build` turns it into a runnable
:class:`~wingwatch.simulate.Simulation`. Validation errors are raised as
:class:`~wingwatch.errors.ScenarioError` with one line per problem, each
naming the field (``faults[1].onset: ...``), under ``invalid scenario:``;
so are the errors of a field found when the scenario is built
(:func:`field_error`).

The paper's two cases are shipped as ``scenarios/paper_no_wind.toml`` and
``scenarios/paper_wind.toml`` (Tables 1 and 2).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import (AfterValidator, BaseModel, Field, StrictInt, StrictStr, ValidationError, field_validator,
                      model_validator)

from wingwatch.actuators import (COMMAND_IGNORING_KINDS, FAILURE_SETTINGS, ActuatorFailure, check_failure_settings,
                                 unused_failure_settings)
from wingwatch.collisions import CollisionMonitor
from wingwatch.comms import CommunicationFailure
from wingwatch.errors import (DesignError, ScenarioError, TopologyError, UnusedSettingWarning, WingwatchError,
                              WingwatchWarning, caller_stacklevel)
from wingwatch.estimator import EstimatorGains, IntermediateEstimator
from wingwatch.formatting import and_listed, setting_value
from wingwatch.health import (BelowThresholdWarning, DetectionThreshold, FaultEstimateSampler, HealthMonitor,
                              PartialAccommodationWarning, disturbance_bound, uncancellable_fault_fraction)
from wingwatch.inputs import FORMATION_NEEDS_THE_LEADER, ControlSource, ZeroInput
from wingwatch.model import CHANNEL_VECTORS, LinearModel
from wingwatch.presets import paper_gains, paper_model, paper_model_differences
from wingwatch.reconfigure import (CutOffByDepartureWarning, CutOffByRadioFailureWarning,
                                    JoinedByRewiringWarning, ScheduleTerms, warn_of_planned_graph_changes)
from wingwatch.sections import (SETTING_ERROR, Section, error_message, field_type, schema_members,
                                setting_error, table_model)
from wingwatch.signals import (ComponentDamage, DisturbanceModel, Exponential, FaultSchedule, Ramp, Sinusoid, Step,
                               WindModel, ramp_limit_problem)
from wingwatch.simulate import RESULT_VARIABLES, Simulation, check_record_period, check_step_count
from wingwatch.supervision import GainGuard, Supervisor, graph_error_system
from wingwatch.timing import (AliasedSignalWarning, SamplePeriodWarning, ShortRunWarning, supervisor_instants,
                              warn_if_aliased, warn_of_late_starts, warn_of_sample_period, whole_multiple)
from wingwatch.tomlfiles import file_label, naming_file, packaged_file, packaged_names, read_toml, toml_text
from wingwatch.topology import (FAMILY_MINIMUM, GraphFamily, Topology, agent_index, agent_indices, default_labels,
                                largest_mean_degree)
from wingwatch.values import is_index, is_number, magnitude_problem, read_pole

__all__ = ["Scenario", "load_scenario", "parse_scenario", "builtin_scenario_path", "BUILTIN_SCENARIOS",
           "BelowThresholdWarning", "UnusedSettingWarning", "UnusedTableWarning", "ShortRunWarning",
           "AliasedSignalWarning", "SamplePeriodWarning", "IneffectiveAccommodationWarning", "RenamedKeyWarning",
           "PaperGainsOnOtherModelWarning", "PaperGainsWithOtherWeightsWarning", "UnflownFaultAccommodationWarning",
           "recordable_variables", "CutOffByDepartureWarning", "CutOffByRadioFailureWarning",
           "JoinedByRewiringWarning"]


class UnusedTableWarning(UnusedSettingWarning):
    """A scenario table is given but nothing reads it (for example [flight] with control.source = 'zero')."""


class RenamedKeyWarning(WingwatchWarning, FutureWarning):
    """A scenario file gives a key by its old name (:data:`RENAMED_FAULT_KEYS`); it is read for one more release.

    A FutureWarning, not a DeprecationWarning: the key is in the user's
    file, and Python hides DeprecationWarnings outside ``__main__``.
    """


class PaperGainsOnOtherModelWarning(WingwatchWarning):
    """``estimator.gains = "paper"`` on a model of the paper's sizes whose matrices differ from eq. 29.

    The printed gains (eq. 30) were designed for eq. 29's A, B, C, E, F;
    on another model nothing but the numerical stability check of eq. 14
    vouches for them.
    """


class PaperGainsWithOtherWeightsWarning(WingwatchWarning):
    """``estimator.gains = "paper"`` with rho1, rho2 or mu other than those the printed gains were designed with.

    Eq. 30's gains go with rho1 = rho2 = 0.5 and mu = 1.2 (Table 2); with
    other weights the error system of eq. 14 changes (mu enters A1 through
    S = mu F^T), and nothing but its numerical stability check vouches for
    the gains.
    """


class IneffectiveAccommodationWarning(PartialAccommodationWarning):
    """Accommodation acts through actuators that ignore the command (lock_in_place, hard_over, floating).

    Their output after the onset does not depend on the command, so the
    correction B^+ F f_hat cannot act through them: it only winds their
    command up (to the flight layer's saturation).
    """


class UnflownFaultAccommodationWarning(PartialAccommodationWarning):
    """Under a flight source, UAVs with additive faults are not accommodated: the flown aircraft never feels them.

    See :meth:`Scenario._compensable_agents`.
    """


#: First run index of an empirical threshold's fault-free calibration runs: far from any study's runs, so
#: that the calibration's random draws are independent of those of the runs the threshold then watches.
CALIBRATION_FIRST_RUN = 2 ** 62

#: Scenario files shipped with the package (``wingwatch run NAME`` accepts these names).
BUILTIN_SCENARIOS = packaged_names("scenarios")


def _rectangular(rows: list[list[float]]) -> list[list[float]]:
    if len({len(row) for row in rows}) > 1:
        raise ValueError(f"rows have different lengths ({', '.join(str(len(row)) for row in rows)})")
    return rows


Matrix = Annotated[list[list[float]], AfterValidator(_rectangular)]
AgentRef = Union[StrictInt, StrictStr]  # an index or a label; strict, so that true is not read as agent 1


class SimulationSection(Section):
    """Time grid and run settings."""

    duration: float = Field(400.0, gt=0, description="simulated time, s")
    dt: float = Field(0.01, gt=0, description="integration step, s")
    record_dt: float = Field(0.1, gt=0, description="output sample period, s")
    estimator_input: Literal["commanded", "applied"] = "commanded"
    runs: int = Field(1, ge=1, description="runs in one batch (seeds by run index)")
    record: list[StrictStr] | None = Field(None, description="trajectory variables recorded (default: all)")
    record_agents: list[AgentRef] | None = Field(
        None, description="UAVs (labels or indices, in the formation's order) whose trajectories are recorded "
                          "(default: all)")

    @field_validator("record")
    @classmethod
    def _recordable(cls, names: list[str] | None) -> list[str] | None:
        """Names of variables a run can record (:func:`recordable_variables`), each once."""
        if names is None:
            return names
        known = recordable_variables()
        if not names:  # refused as record_agents = [] is: a run that records nothing has no metrics or figures
            raise ValueError("[] names no variable: name at least one to record (or leave record out to record "
                             f"every one); a run records {', '.join(known)}")
        unknown = [name for name in names if name not in known]
        if unknown:
            raise ValueError(f"unknown variable(s) {', '.join(map(repr, unknown))}; a run records "
                             f"{', '.join(known)}")
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise ValueError(f"names {', '.join(repeated)} more than once")
        return names

    @model_validator(mode="after")
    def _records_inside_the_run(self):
        check_record_period(self.duration, self.record_dt)  # a ScenarioError is a ValueError
        return self

    @model_validator(mode="after")
    def _steps_within_reach(self):
        check_step_count(self.duration, self.dt)  # a ScenarioError is a ValueError
        return self


#: Why a run may not record a variable that ``[simulation] record`` names: the variable -> when it is recorded.
CONDITIONAL_VARIABLES = {"wind_speed": "only with a wind model ([disturbances.wind], enabled)",
                         "f_equivalent": "only where an actuator failure can make the applied input differ from "
                                         "the one the estimator is told (estimator_input = 'commanded') and the "
                                         "model's input errors are faults through F"}


def recordable_variables() -> tuple[str, ...]:
    """The trajectory variables a scenario's run can record (``[simulation] record``): ``RESULT_VARIABLES``, then
    those of the flight layer (``control.source = "flight"``) and of its collision handling (``[flight.collision]``)."""
    from wingwatch.flight.kernel import COLLISION_VARIABLES, EXTRA_VARIABLES

    return RESULT_VARIABLES + tuple(EXTRA_VARIABLES) + tuple(COLLISION_VARIABLES)


#: The keys of ``[model]`` that label its channels (LinearModel's keywords of the same names).
MODEL_LABEL_KEYS = tuple(f"{vector}_{label}" for vector in CHANNEL_VECTORS for label in ("names", "units"))


class ModelSection(Section):
    """The per-agent linear model: a preset or explicit matrices."""

    preset: Literal["paper"] | None = Field(None, description="default 'paper' when no matrices are given")
    A: Matrix | None = None
    B: Matrix | None = None
    C: Matrix | None = None
    E: Matrix | None = None
    F: Matrix | None = None
    state_names: list[str] | None = Field(None, description="one per state (default x1, x2, ...)")
    input_names: list[str] | None = Field(None, description="one per input of B (default u1, u2, ...)")
    fault_names: list[str] | None = Field(None, description="one per fault channel of F (default f1, f2, ...)")
    disturbance_names: list[str] | None = Field(None, description="one per disturbance channel of E (default d1, ...)")
    output_names: list[str] | None = Field(None, description="one per output of C (default y1, y2, ...)")
    state_units: list[str] | None = Field(None, description="one per state; '' where unknown")
    input_units: list[str] | None = Field(None, description="one per input of B")
    fault_units: list[str] | None = Field(None, description="one per fault channel of F")
    disturbance_units: list[str] | None = Field(None, description="one per disturbance channel of E")
    output_units: list[str] | None = Field(None, description="one per output of C")

    @model_validator(mode="after")
    def _preset_or_matrices(self):
        given = [name for name in "ABCEF" if getattr(self, name) is not None]
        if self.preset is None and given and len(given) != 5:
            missing = [name for name in "ABCEF" if getattr(self, name) is None]
            raise ValueError(f"without a preset, give all of A, B, C, E, F (missing {', '.join(missing)})")
        if self.preset is not None and given:
            raise ValueError(f"give either preset or matrices, not both (found preset and {', '.join(given)})")
        return self

    @property
    def n_states(self) -> int:
        """The number of states of each UAV's model, read from A or from the preset without building the model."""
        return paper_model().n_states if self.A is None else len(self.A)

    def build(self) -> LinearModel:
        """The preset's model (its channels' names and units replaced where given), or the matrices'."""
        given = {key: tuple(getattr(self, key)) for key in MODEL_LABEL_KEYS if getattr(self, key)}
        if self.preset == "paper" or not any(getattr(self, name) is not None for name in "ABCEF"):
            return dataclasses.replace(paper_model(), **given)
        return LinearModel(self.A, self.B, self.C, E=self.E, F=self.F, **given)


#: The random family's mean degree where a scenario gives none.
DEFAULT_MEAN_DEGREE = 6.0

#: The topology presets: name -> constructor.
TOPOLOGY_PRESETS = {"paper_both_way": Topology.paper_both_way, "paper_fig4": Topology.paper_fig4}


class TopologySection(Section):
    """The communication graph: a preset, a generated family, an edge list or an adjacency matrix."""

    preset: Literal["paper_both_way", "paper_fig4"] | None = Field(
        None, description="default 'paper_both_way' when no family, edges or adjacency are given")
    family: GraphFamily | None = Field(None, description="a graph generated for n_agents UAVs (Topology.family)")
    n_agents: int | None = Field(None, description="UAVs of a family or an edge list, at least the fewest its graph "
                                 "has (FAMILY_MINIMUM; 1, the leader, for edges)")
    mean_degree: float | None = Field(None, ge=2, description="mean degree of the random family, in [2, "
                                      "max(n_agents - 1, 6)]: 2 is the bare ring (default 6)")
    graph_seed: int | None = Field(None, ge=0, description="seed of the random family's chords (default 0)")
    edges: list[list[Any]] | None = Field(
        None, description="[receiver, sender] pairs, or [receiver, sender, weight] triples (weight 1 for a pair); "
        "each agent an index or a label")
    adjacency: Matrix | None = None
    directed: bool = False
    labels: list[str] | None = None

    @model_validator(mode="after")
    def _one_source(self):
        sources = [name for name in ("family", "edges", "adjacency") if getattr(self, name) is not None]
        if self.preset is not None and sources:
            raise ValueError(f"give either preset or {sources[0]}, not both")
        if len(sources) > 1:
            raise ValueError(f"give one of family (with n_agents), edges (with n_agents) or adjacency, "
                             f"not {' and '.join(sources)}")
        if (self.edges is not None or self.family is not None) and self.n_agents is None:
            raise ValueError(f"{sources[0]} needs n_agents")
        if self.n_agents is not None and self.adjacency is not None:
            size = f"{len(self.adjacency)} x {len(self.adjacency[0]) if self.adjacency else 0}"
            but = "and" if len(self.adjacency) == self.n_agents else "but"
            raise setting_error("n_agents", f"{self.n_agents}, {but} adjacency is {size} (an adjacency matrix gives "
                                "the number of UAVs by its size): remove n_agents, which goes with edges or family")
        if self.n_agents is not None and self.edges is None and self.family is None:
            raise ValueError("n_agents needs edges or family (the presets have 4 agents)")
        least = FAMILY_MINIMUM[self.family] if self.family is not None else 1
        if self.n_agents is not None and self.n_agents < least:
            graph = (f"a {self.family} graph needs at least {least} agents" if self.family is not None
                     else "a graph of edges needs at least 1 agent, the leader")
            raise setting_error("n_agents", f"{self.n_agents}, but {graph}")
        if self.source in ("family", "preset") and self.directed:
            graphs = "the generated families" if self.family is not None else "the presets (eqs. 28 and 20)"
            raise setting_error("directed", f"true, but {graphs} are undirected; give edges or adjacency for a "
                                "directed graph")
        return self

    @model_validator(mode="after")
    def _edges_of_known_agents(self):
        """Each edge ``[receiver, sender]`` or ``[receiver, sender, weight]``, agents by index or by a label of
        ``labels`` (default ``L, F1, ...``), the weight a finite number: else one error naming the edge
        (``edges[1]``), not one per form of a union."""
        for k, edge in enumerate(self.edges or ()):
            agents_ok = all(is_index(a) or (isinstance(a, str) and a.strip()) for a in edge[:2])
            weight_ok = len(edge) == 2 or (len(edge) == 3 and is_number(edge[2]))
            if len(edge) not in (2, 3) or not agents_ok or not weight_ok:
                raise setting_error(f"edges[{k}]", f"{list(edge)!r} is not an edge: write [receiver, sender] or "
                                    "[receiver, sender, weight], each agent an index >= 0 or a label, the weight a "
                                    "number")
        if self.edges is not None:  # a weight is a float, as the file's [2, 1, 2] was read before labels were
            object.__setattr__(self, "edges", [[*edge[:2], float(edge[2])] if len(edge) == 3 else list(edge)
                                               for edge in self.edges])  # taken: a stored campaign's fingerprint
        if self.edges is not None and self.n_agents is not None:
            self.edge_indices()
        return self

    def edge_indices(self) -> list[tuple]:
        """``edges`` with each agent given by its label replaced by its index (:attr:`labels`, default ``L, F1,
        ...``; :func:`~wingwatch.topology.agent_indices`); a label not among them, an index outside
        0 .. n_agents - 1, or an edge from a UAV to itself (a self-loop) is refused naming its edge (``edges[0]``),
        and ``labels`` of another number than ``n_agents``, which would resolve the edges' agents against the
        wrong formation, naming ``labels``."""
        labels = list(self.labels or default_labels(self.n_agents))
        if len(labels) != self.n_agents:
            raise setting_error("labels", f"{len(labels)} names for {self.n_agents} agents (n_agents): give one "
                                "name per UAV, in the order of their indices")
        index = {label: k for k, label in enumerate(labels)}  # one table for every edge, not one per edge
        resolved = []
        for k, edge in enumerate(self.edges):
            receiver, sender = agent_indices(edge[:2], index, error=lambda said: setting_error(f"edges[{k}]", said))
            if receiver == sender:
                raise setting_error(f"edges[{k}]", f"{list(edge)!r} links {labels[receiver]} to itself (a "
                                    "self-loop): an edge joins two different UAVs (eq. 5 sets Gamma_ii = 0); "
                                    "remove it")
            resolved.append((receiver, sender, *edge[2:]))
        return resolved

    @model_validator(mode="after")
    def _link_weights_within_reach(self):
        """Refuse a link weight above :data:`~wingwatch.values.MAX_MAGNITUDE`, naming its edge (``edges[1]``)."""
        for k, edge in enumerate(self.edges or ()):
            if len(edge) == 3 and (problem := magnitude_problem(edge[2])):
                raise setting_error(f"edges[{k}]", f"the weight {problem}")
        if self.adjacency is not None and (problem := magnitude_problem(self.adjacency)):
            raise setting_error("adjacency", problem)
        return self

    @model_validator(mode="after")
    def _mean_degree_within_reach(self):
        """Refuse a random family's ``mean_degree`` above the largest its ``n_agents`` can have."""
        if self.family == "random" and self.mean_degree is not None and self.n_agents is not None:
            most = largest_mean_degree(self.n_agents)
            if self.mean_degree > most:
                raise setting_error("mean_degree", f"{self.mean_degree:g} is more than {most}, the largest for "
                                    f"{self.n_agents} UAVs (n_agents - 1, every UAV linked to every other, "
                                    "or 6 if that is less)")
        return self

    def unused_settings(self) -> list[str]:
        """The given settings of the random family that the graph does not read, each with why.

        Not refused, so that a campaign can sweep ``family`` over a base
        scenario that sets them.
        """
        if self.family == "random":
            return []
        graph = (f"family = {self.family!r}" if self.family is not None else f"given by {self.source}"
                 if self.source != "preset" else f"the preset {self.preset or 'paper_both_way'!r}")
        return [f"{name} (only family = 'random' reads it; this graph is {graph})"
                for name in ("mean_degree", "graph_seed") if getattr(self, name) is not None]

    @property
    def source(self) -> str:
        """The key that gives the graph: ``family``, ``edges``, ``adjacency`` or ``preset`` (also the default)."""
        return next((name for name in ("family", "edges", "adjacency") if getattr(self, name) is not None), "preset")

    @property
    def agent_count(self) -> int:
        """The number of UAVs the section gives, read without building the graph."""
        if self.n_agents is not None:
            return self.n_agents
        if self.adjacency is not None:
            return len(self.adjacency)
        return TOPOLOGY_PRESETS[self.preset or "paper_both_way"]().n_agents

    def build(self, leader_required: str | None = None) -> Topology:
        """The graph, labelled. With ``leader_required`` (why every UAV needs the leader's information: the
        flight layer's), refused (ScenarioError naming ``edges`` or ``adjacency``) if it does not reach every
        UAV; without, such a graph is simulated, and the Simulation warns of it
        (:meth:`~wingwatch.topology.Topology.check_leader_reach`)."""
        labels = tuple(self.labels or ())
        if self.family is not None:
            topo = Topology.family(self.family, self.n_agents,
                                   DEFAULT_MEAN_DEGREE if self.mean_degree is None else self.mean_degree,
                                   self.graph_seed or 0)
        elif self.edges is not None:
            topo = Topology.from_edges(self.n_agents, self.edge_indices(), directed=self.directed)
        elif self.adjacency is not None:
            topo = Topology(self.adjacency, directed=self.directed)
        else:
            topo = TOPOLOGY_PRESETS[self.preset or "paper_both_way"]()
        if labels:
            topo = Topology(topo.adjacency_sparse, topo.directed, topo.pinning, labels)
        if leader_required is None:
            return topo
        try:
            return topo.check_leader_reach(leader_required)
        except TopologyError as exc:
            raise ScenarioError(f"topology.{self.source}: {exc}") from None


#: The estimator's weights where a scenario gives none (Table 2).
WEIGHT_DEFAULTS = {"rho1": 0.5, "rho2": 0.5, "mu": 1.2}


def _checked_pole(value):
    """``value`` if :func:`~wingwatch.values.read_pole` reads it (the scenario keeps the text, so that it is written
    back as given), else the ValueError naming it."""
    read_pole(value)
    return value


Pole = Annotated[Any, AfterValidator(_checked_pole)]


class EstimatorSection(Section):
    """Estimator gains: the paper's, inline, from a design file, designed at start, or placed poles."""

    gains: Literal["paper", "inline", "file", "design", "poles"] = "paper"
    K1: Matrix | None = None
    K2: Matrix | None = None
    K3: Matrix | None = None
    K4: Matrix | None = None
    file: str | None = None
    rho1: float | None = Field(None, gt=0, description="weight rho1 (default 0.5, Table 2)")
    rho2: float | None = Field(None, ge=0, description="weight rho2 (default 0.5, Table 2); 0: the decentralised "
                               "estimator, each UAV using its own output alone")
    mu: float | None = Field(None, gt=0, description="S = mu F^T (default 1.2, Table 2)")
    design: dict[str, Any] = Field(default_factory=dict, description="options of wingwatch.design.DesignOptions")
    poles: list[Pole] | None = Field(
        None, description="gains = 'poles': the poles of A1 - rho1 [K1; K3] C1 (1/s), complex ones as text '-3+4j'")

    @field_validator("rho1", "rho2", "mu", "K1", "K2", "K3", "K4")
    @classmethod
    def _within_reach(cls, value):
        """Refuse a weight or an inline gain's entry above :data:`~wingwatch.values.MAX_MAGNITUDE`, as
        :class:`~wingwatch.estimator.EstimatorGains` does: the estimator's matrices would overflow."""
        if value is not None and (problem := magnitude_problem(value)):
            raise ValueError(problem)
        return value

    @model_validator(mode="after")
    def _consistent(self):
        inline = [k for k in ("K1", "K2", "K3", "K4") if getattr(self, k) is not None]
        if self.gains == "inline" and len(inline) != 4:
            raise ValueError("gains = 'inline' needs K1, K2, K3 and K4")
        if self.gains != "inline" and inline:
            raise ValueError(f"{', '.join(inline)} given but gains = '{self.gains}' (use gains = 'inline')")
        if self.gains == "file" and not self.file:
            raise ValueError("gains = 'file' needs file = 'path/to/design.json'")
        if self.gains != "design" and self.design:
            raise ValueError("design options given but gains is not 'design'")
        if (self.gains == "poles") != (self.poles is not None):
            raise ValueError("gains = 'poles' needs poles = [...] (n + q poles of A1 - rho1 [K1; K3] C1)"
                             if self.gains == "poles" else
                             f"poles given but gains = '{self.gains}' (use gains = 'poles')")
        if self.gains == "poles" and self.rho2:
            raise ValueError(f"rho2 = {setting_value(self.rho2)} with gains = 'poles': pole placement gives the "
                             "decentralised estimator (rho2 = 0), as the distributed one's graph modes depend on the "
                             "Laplacian's eigenvalues and are not placed; remove rho2 or set it to 0")
        return self

    @model_validator(mode="after")
    def _weights_given_once(self):
        """Refuse a weight given in this table and in ``[estimator.design]`` with different values.

        With ``gains = "design"`` both are the design's rho1, rho2 and mu
        (eq. 9, S = mu F^T): the design table's value would silently win
        over this table's, so a file that gives two values is ambiguous.
        """
        twice = [name for name in WEIGHT_DEFAULTS if getattr(self, name) is not None and name in self.design]
        clashes = [f"{name} = {setting_value(getattr(self, name))} and design.{name} = "
                   f"{setting_value(self.design[name])}" for name in twice if self.design[name] != getattr(self, name)]
        if clashes:
            raise ValueError(f"{'; '.join(clashes)} differ: both are a weight the design uses (rho1 and rho2 of "
                             "eq. 9, mu of S = mu F^T), and [estimator.design]'s would win; give each weight once")
        return self

    @property
    def given_weights(self) -> dict[str, float]:
        """rho1, rho2 and mu as this table gives them, leaving out those it does not give."""
        return {name: getattr(self, name) for name in WEIGHT_DEFAULTS if getattr(self, name) is not None}

    @property
    def weights(self) -> dict[str, float]:
        """rho1, rho2 and mu as given, Table 2's values where not (rho2 = 0 for gains = 'poles', decentralised)."""
        defaults = {**WEIGHT_DEFAULTS, "rho2": 0.0} if self.gains == "poles" else WEIGHT_DEFAULTS
        return {name: default if getattr(self, name) is None else getattr(self, name)
                for name, default in defaults.items()}


class _FaultBase(Section):
    agent: AgentRef = Field(description="agent index (0 = leader) or label (L, F1, ...)")
    channel: int = Field(0, ge=0)
    onset: float = Field(0.0, ge=0, description="s")
    enabled: bool = True


class StepFault(_FaultBase):
    kind: Literal["step"]
    amplitude: float

    def signal(self):
        return Step(self.amplitude, self.onset)


class ExponentialFault(_FaultBase):
    kind: Literal["exponential"]
    amplitude: float
    rate_constant: float = Field(description="decay rate constant, 1/s (Exponential.rate_constant)")
    time_origin: Literal["absolute", "onset"] = "absolute"

    def signal(self):
        return Exponential(self.amplitude, self.rate_constant, self.onset, self.time_origin)


class SinusoidFault(_FaultBase):
    kind: Literal["sinusoid"]
    amplitude: float
    angular_frequency: float = Field(description="rad/s")
    phase: float = Field(0.0, description="rad; 0 gives a cosine")
    time_origin: Literal["absolute", "onset"] = "absolute"

    def signal(self):
        return Sinusoid(self.amplitude, self.angular_frequency, self.phase, self.onset, self.time_origin)


class RampFault(_FaultBase):
    kind: Literal["ramp"]
    slope: float = Field(description="fault units per s")
    limit: float | None = Field(None, description="saturation level (fault units), the sign of slope; none: unbounded")

    @model_validator(mode="after")
    def _limit_reachable(self):
        problem = ramp_limit_problem(self.slope, self.limit)
        if problem:
            raise setting_error("limit", problem)
        return self

    def signal(self):
        return Ramp(self.slope, self.onset, self.limit)


FaultEntry = Annotated[Union[StepFault, ExponentialFault, SinusoidFault, RampFault], Field(discriminator="kind")]

#: The kinds of ``[[faults]]`` entries, in the order of :data:`FaultEntry`'s members (read from their ``kind``).
FAULT_KINDS = tuple(get_args(member.model_fields["kind"].annotation)[0] for member in get_args(get_args(FaultEntry)[0]))

#: Keys of ``[[faults]]`` renamed, per kind: old name -> new name (the field of the signal in wingwatch.signals).
#: The old names are read, with a :class:`RenamedKeyWarning`, for one release.
RENAMED_FAULT_KEYS = {"exponential": {"rate": "rate_constant"}}


def _renamed_fault_keys(k: int, entry):
    """Fault entry ``k`` with its old key names (:data:`RENAMED_FAULT_KEYS`) replaced, each warned of."""
    kind = entry.get("kind") if isinstance(entry, dict) else None
    renamed = RENAMED_FAULT_KEYS.get(kind, {}) if isinstance(kind, str) else {}  # a bad kind: validation says so
    for old, new in renamed.items():
        if old not in entry:
            continue
        if new in entry:
            raise ValueError(f"faults[{k}] gives both {old} and {new}; {old} is the old name of {new}: give {new} "
                             "alone")
        warnings.warn(f"faults[{k}].{old} is now called {new} (as in wingwatch.signals.{entry['kind'].capitalize()});"
                      f" {old} is read for one more release: rename it in the scenario file", RenamedKeyWarning,
                      stacklevel=caller_stacklevel())
        entry = {new if key == old else key: value for key, value in entry.items()}
    return entry


class ActuatorFailureEntry(Section):
    """An actuator failure (eqs. 17-18); each kind takes only the settings it reads."""

    agent: AgentRef
    kind: Literal["lock_in_place", "hard_over", "floating", "loss_of_effectiveness"]
    onset: float = Field(ge=0)
    value: float | None = Field(None, description="m/s^2: hard_over's stop (required), floating's output (0)")
    effectiveness: float | None = Field(None, ge=0, lt=1, description="loss_of_effectiveness only (required)")
    channel: int = Field(0, ge=0)
    enabled: bool = True

    @model_validator(mode="after")
    def _settings_of_the_kind(self):
        check_failure_settings(self.kind, *self.read_settings())  # a ScenarioError is a ValueError
        return self

    def read_settings(self) -> tuple[float | None, float | None]:
        """(value, effectiveness) as the kind reads them: a setting it does not read is dropped (and warned
        of when the scenario is built, :meth:`unused_settings`), so that a campaign can sweep the kind."""
        used = FAILURE_SETTINGS[self.kind][0]
        return (self.value if "value" in used else None, self.effectiveness if "effectiveness" in used else None)

    def unused_settings(self) -> list[str]:
        """The given settings the kind does not read, each with what the kind does."""
        return unused_failure_settings(self.kind, self.value, self.effectiveness)


class DamageSection(Section):
    """Component damage, eq. 31."""

    enabled: bool = True
    scale: float = 0.5
    time_constant: float = Field(3.0, ge=0)
    low: float = -2.0
    high: float = 2.0
    sample_period: float = Field(0.1, gt=0, description="hold period of the random factor, s")
    shared: bool = False
    channel: int = Field(0, ge=0)

    @model_validator(mode="after")
    def _range(self):
        if self.low > self.high:
            raise ValueError(f"low ({self.low}) must not exceed high ({self.high})")
        return self


class WindSection(Section):
    """Wind, eqs. 23-26 with Table 2's parameters."""

    enabled: bool = True
    constant_range: tuple[float, float] = (-2.0, 2.0)
    static_max_range: tuple[float, float] = (-5.0, 5.0)
    dynamic_max_range: tuple[float, float] = (-15.0, 15.0)
    t0: float = Field(5.0, ge=0)
    t1: float = Field(30.0, ge=0)
    t2: float = Field(400.0, ge=0)
    gust_frequency_hz: float = Field(1.0, gt=0)
    sample_period: float = Field(0.1, gt=0)
    ramp_form: Literal["continuous", "literal"] = "continuous"
    gust_form: Literal["additive", "phase"] = "additive"
    shared: bool = True
    direction_deg: float = 0.0
    channel: int = Field(0, ge=0)


class DisturbanceSection(Section):
    damage: DamageSection | None = None
    wind: WindSection | None = None


class CommunicationFailureEntry(Section):
    """A radio failure (Section 2.2.2 (3)); a permanent one makes the UAV leave by default."""

    agent: AgentRef
    kind: Literal["transmitter", "receiver", "transceiver"]
    start: float = Field(ge=0, description="s")
    end: float | None = Field(None, description="s; omit for a permanent failure")
    leave: bool | None = Field(None, description="leave the formation (default: when permanent)")
    enabled: bool = True


class ReconfigurationSection(Section):
    """What happens when a UAV leaves: the rewiring rule and the gain re-verification policy."""

    rewire: Literal["lowest_follower", "leader", "none"] = "lowest_follower"
    on_uncertified: Literal["stop", "redesign", "continue"] = "stop"
    tolerance: float = Field(0.01, ge=0, description="accepted relative rise of the H-infinity norm")


#: The health monitor's RMS window (s) and empirical calibration runs where a scenario gives none.
DEFAULT_WINDOW = 2.0
DEFAULT_CALIBRATION_RUNS = 4

#: The period (s) of the supervisors when no health monitor sets it (the collision supervisor alone).
DEFAULT_SUPERVISOR_PERIOD = 0.1


def off_the_time_grid(period: str, dt: float) -> str:
    """Why a supervisor ``period`` (its value, as told) that is no whole number of steps ``dt`` (s) is refused."""
    return (f"{period} must be a whole number >= 1 of steps of simulation.dt = {dt:g} s: the supervisors are "
            "called at steps of the run")


class HealthSection(Section):
    """The health monitor: detection threshold, evaluation, accommodation."""

    enabled: bool = True
    threshold: Literal["rms", "peak", "empirical"] = "rms"
    disturbance_bound: Union[float, Literal["auto"]] = Field(
        "auto", description="RMS (rms) or peak (peak) bound of d in m/s; 'auto' derives it from the disturbance models")
    window: float | None = Field(None, gt=0, description="evaluation window of the RMS methods, s (default 2 s)")
    period: float = Field(0.1, gt=0, description="evaluation period, s")
    confirm: int = Field(3, ge=1, description="consecutive evaluations above the threshold before an alarm")
    margin: float = Field(1.2, ge=1.0, description="safety factor on the threshold")
    calibration_runs: int | None = Field(None, ge=1, description="fault-free runs for the empirical threshold "
                                         "(default 4)")
    crosstalk_fraction: float = Field(0.1, ge=0, lt=1, description="beyond 24 UAVs (no leak gains of the "
                                      "stacked error system): J below this fraction of a neighbour's J is taken "
                                      "as crosstalk from the neighbour's fault, not a fault")
    accommodate: bool = False
    common_cause_agents: int | None = Field(None, ge=0, description="UAVs alarming within one evaluation window "
                                            "with the same sign of f_hat on one channel that raise a "
                                            "common_cause_suspected event (default: 3 or half the formation, "
                                            "whichever is more; 0: no such event)")

    @field_validator("common_cause_agents")
    @classmethod
    def _a_group(cls, value):
        """Refuse 1: one UAV alarming is no common cause, and 1 would read as neither a group nor off (0)."""
        if value == 1:
            raise ValueError("1 UAV alarming alone is no common cause: give at least 2 UAVs, or 0 to raise no "
                             "common_cause_suspected event")
        return value

    @field_validator("disturbance_bound")
    @classmethod
    def _positive(cls, value):
        if value != "auto" and not value > 0:
            raise ValueError("disturbance_bound must be > 0 or 'auto'")
        return value

    def check_period(self, duration: float | None, dt: float | None = None) -> None:
        """Refuse (ValueError) a period longer than a run of ``duration`` s, or of no whole number of steps ``dt``
        (s), then a window of no whole periods.

        The window is refused rather than rounded to a whole number of
        periods by J's evaluation. The period comes first: one longer than the
        run, or between steps, is the mistake, and the default window of 2 s,
        no whole number of such periods, would otherwise be blamed for it.
        ``duration`` and ``dt`` None (the run's are invalid) or a switched-off
        monitor skip the period.
        """
        if self.enabled and duration is not None and self.period > duration:
            raise setting_error("period", f"{self.period:g} s is longer than the run (simulation.duration = "
                                f"{duration:g} s): the monitor evaluates every period from t = period on, so it "
                                "would never evaluate and the health timeline would be empty; shorten the period")
        if self.enabled and dt is not None and not whole_multiple(self.period, dt):
            given = "" if "period" in self.model_fields_set else " (the default)"
            raise setting_error("period", off_the_time_grid(f"{self.period:g} s{given}", dt))
        if self.threshold != "peak" and not whole_multiple(self.evaluation_window, self.period):
            raise setting_error("window", f"{self.evaluation_window:g} s must be a whole number >= 1 of evaluation "
                                f"periods (health.period = {self.period:g} s): J is the RMS of the last window / "
                                "period evaluations")

    @property
    def evaluation_window(self) -> float:
        """The RMS window T in s: ``window``, or 2 s where none is given."""
        return DEFAULT_WINDOW if self.window is None else self.window

    def unused_settings(self, n_agents: int) -> list[str]:
        """The given settings the chosen threshold method does not read, and those a formation of ``n_agents``
        UAVs can never act on, each with why."""
        unused = []
        if self.common_cause_agents is not None and self.common_cause_agents > n_agents:
            unused.append(f"common_cause_agents ({self.common_cause_agents} is more than the formation's {n_agents} "
                          "UAVs, so no common_cause_suspected event can be raised; give at most "
                          f"{n_agents}, 0 to switch the event off, or leave it out for the default)")
        if self.threshold == "peak" and self.window is not None:
            unused.append("window (the peak threshold bounds |f_hat| at every evaluation, it has no window)")
        if self.threshold == "empirical" and self.disturbance_bound != "auto":
            unused.append("disturbance_bound (the empirical threshold is calibrated from fault-free runs)")
        if self.threshold != "empirical" and self.calibration_runs is not None:
            unused.append(f"calibration_runs (only the empirical threshold calibrates; this one is "
                          f"{self.threshold!r})")
        return unused


class CollisionSection(Section):
    """Collision handling (needs the flight layer's [flight.collision] detection)."""

    enabled: bool = True
    damaged: bool = Field(True, description="colliding UAVs leave the formation (true) or stay (false)")


class ControlSection(Section):
    """Where u comes from: zero input, or the formation flight layer ([flight] table)."""

    source: Literal["zero", "flight"] = "zero"


class Scenario(Section):
    """A validated scenario file."""

    name: str = "scenario"
    description: str = ""
    seed: int = Field(0, ge=0, lt=2 ** 63)
    simulation: SimulationSection = SimulationSection()
    model: ModelSection = ModelSection()
    topology: TopologySection = TopologySection()
    estimator: EstimatorSection = EstimatorSection()
    initial_state: list[float] | Matrix | None = None
    faults: list[FaultEntry] = Field(default_factory=list)
    actuator_failures: list[ActuatorFailureEntry] = Field(default_factory=list)
    disturbances: DisturbanceSection = DisturbanceSection()
    control: ControlSection = ControlSection()
    flight: dict[str, Any] | None = None
    communication_failures: list[CommunicationFailureEntry] = Field(default_factory=list)
    reconfiguration: ReconfigurationSection = ReconfigurationSection()
    health: HealthSection | None = None
    collisions: CollisionSection | None = None
    source_text: str = Field("", exclude=True, repr=False)
    source_dir: str = Field(".", exclude=True, repr=False)
    source_file: str = Field("", exclude=True, repr=False, description="the file's label in messages (file_label)")
    changed_since: tuple[str, ...] = Field((), exclude=True, repr=False,
                                           description="the top-level settings with_overrides changed since the file")

    @field_validator("name")
    @classmethod
    def _name(cls, value: str) -> str:
        if not value.strip():
            raise ValueError("name must not be empty")
        return value

    @field_validator("faults", mode="before")
    @classmethod
    def _fault_keys(cls, value):
        """Read the old names of renamed keys (:data:`RENAMED_FAULT_KEYS`), with a warning."""
        if not isinstance(value, list):
            return value
        return [_renamed_fault_keys(k, entry) for k, entry in enumerate(value)]

    @field_validator("health")
    @classmethod
    def _health_period_within_the_run(cls, health, info):
        """The health period against the run's duration, then its window (:meth:`HealthSection.check_period`)."""
        if health is not None:
            simulation = info.data.get("simulation")  # validated before health, absent if invalid
            health.check_period(*(None, None) if simulation is None else (simulation.duration, simulation.dt))
        return health

    @model_validator(mode="after")
    def _supervised_on_the_time_grid(self):
        """Refuse a collision supervisor's period that is no whole number of steps ``simulation.dt``.

        The supervisors (health monitor, collision supervisor) are called at
        steps of the run: a period between steps was refused when the
        simulation was built, as its internal ``supervisor_period``. A health
        monitor's period (``health.period``) is checked with the monitor
        (:meth:`HealthSection.check_period`); without one, the collision
        supervisor's is :data:`DEFAULT_SUPERVISOR_PERIOD`.
        """
        monitored = self.health is not None and self.health.enabled
        supervised = self.supervisor_period is not None
        if supervised and not monitored and not whole_multiple(self.supervisor_period, self.simulation.dt):
            raise setting_error("collisions", off_the_time_grid(
                f"the collision supervisor's period, {self.supervisor_period:g} s without a health monitor,",
                self.simulation.dt))
        return self

    @property
    def supervisor_period(self) -> float | None:
        """The period (s) of the supervisors: ``health.period``, else :data:`DEFAULT_SUPERVISOR_PERIOD`; None
        when neither a health monitor nor a collision supervisor is switched on."""
        if self.health is not None and self.health.enabled:
            return self.health.period
        if self.collisions is not None and self.collisions.enabled:
            return DEFAULT_SUPERVISOR_PERIOD
        return None

    @field_validator("initial_state", mode="before")
    @classmethod
    def _state(cls, value):
        """One message for either form (a state for every UAV, or one row per UAV) instead of one per form."""
        if value is None:
            return value
        try:
            state = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("must be a list of numbers, or a list of equally long lists of numbers "
                             "(one per UAV)") from None
        if state.ndim not in (1, 2):
            raise ValueError(f"must be a list or a list of lists, got {state.ndim} levels of lists")
        if not np.all(np.isfinite(state)):
            raise ValueError("must be finite; it holds NaN or infinity")
        return value

    @field_validator("initial_state")
    @classmethod
    def _state_of_every_uav(cls, value, info):
        """The state's shape against the model's states and the graph's UAVs (validated before it)."""
        model, topology = info.data.get("model"), info.data.get("topology")
        if value is None or model is None or topology is None:
            return value
        n_states, n_agents = model.n_states, topology.agent_count
        shape = np.shape(value)
        if shape not in ((n_states,), (n_agents, n_states)):
            got = f"{shape[0]} numbers" if len(shape) == 1 else f"{shape[0]} rows of {shape[1]}"
            raise ValueError(f"must be {n_states} numbers (a state of the model, the same for every UAV) or "
                             f"{n_agents} rows of {n_states} (one state per UAV); got {got}")
        return value

    # built objects ------------------------------------------------------
    def build_model(self) -> LinearModel:
        """The agent model, with errors naming the ``model`` section."""
        return _named("model", self.model.build)

    def build_topology(self) -> Topology:
        """The graph, with errors naming the ``topology`` section; its unused settings warned of."""
        _warn_of_unused("topology", self.topology.unused_settings())
        leader_required = FORMATION_NEEDS_THE_LEADER if self.control.source == "flight" else None
        return _named("topology", lambda: self.topology.build(leader_required))

    def agent_index(self, agent: int | str, where: str, topology: Topology) -> int:
        """The index in ``topology`` of the ``agent`` (an index or a label) of the entry ``where``
        (``faults[0]``), or a :func:`field_error` of ``where.agent`` (:func:`~wingwatch.topology.agent_index`)."""
        return agent_index(agent, topology.labels, f"{where}.agent", field_error)

    def check_references(self, model: LinearModel, topology: Topology) -> None:
        """Refuse an agent or a channel that the formation or the model lacks, in switched-off entries too.

        A campaign can sweep ``enabled`` (``faults[1].enabled``): an entry
        switched off here is checked as if it were on, so that a wrong
        reference fails now rather than at the sweep point that switches it
        on. Faults, actuator and communication failures name an agent; faults,
        actuator failures and the disturbance tables name a channel. (The
        other tables that can be switched off, health and collisions, name
        neither.)
        """
        channels = {"faults": (model.n_faults, "fault channel"), "actuator_failures": (model.n_inputs, "input"),
                    "disturbances": (model.n_disturbances, "disturbance channel")}
        for section, where, entry in self._switchable_entries():
            if section != "disturbances":
                self.agent_index(entry.agent, where, topology)
            if section in channels and entry.channel >= channels[section][0]:
                count, kind = channels[section]
                raise field_error(f"{where}.channel: {entry.channel} outside 0..{count - 1}: the model has {count} "
                                  f"{kind}{'' if count == 1 else 's'}")

    def _switchable_entries(self):
        """(section, field, entry) of every entry and table that names an agent or a channel, switched on or off."""
        for section in ("faults", "actuator_failures", "communication_failures"):
            for k, entry in enumerate(getattr(self, section)):
                yield section, f"{section}[{k}]", entry
        for name in ("damage", "wind"):
            if (table := getattr(self.disturbances, name)) is not None:
                yield "disturbances", f"disturbances.{name}", table

    def design_file_path(self) -> Path | None:
        """The design file of ``gains = "file"``, relative paths taken from the scenario file's folder (else None)."""
        if self.estimator.file is None:
            return None
        path = Path(self.estimator.file)
        return path if path.is_absolute() else Path(self.source_dir) / path

    def paper_gains_misfit(self, model: LinearModel) -> str | None:
        """Why the paper's printed gains (eq. 30) cannot serve ``model`` (their sizes differ), or None."""
        g = paper_gains()
        sizes = (model.n_states, model.n_faults, model.n_outputs)
        paper = (g.K1.shape[0], g.K3.shape[0], g.K1.shape[1])
        if sizes == paper:
            return None
        return (f"{self._paper_gains_setting()}: the paper's printed gains (eq. 30) fit only the paper's model "
                f"(eq. 29: n = {paper[0]} states, q = {paper[1]} fault, p = {paper[2]} outputs), and this model has "
                f"n = {sizes[0]}, q = {sizes[1]}, p = {sizes[2]}")

    def _paper_gains_setting(self) -> str:
        """``estimator.gains = 'paper'``, and whether it is the default, for messages."""
        return "estimator.gains = 'paper'" + ("" if "gains" in self.estimator.model_fields_set else " (the default)")

    def _warn_of_paper_gains_on_another_model(self, model: LinearModel) -> None:
        """Warn (:class:`PaperGainsOnOtherModelWarning`) when the printed gains meet matrices other than eq. 29's."""
        differ = paper_model_differences(model)
        if differ:
            names = and_listed(differ)
            warnings.warn(f"{self._paper_gains_setting()}: the printed gains (eq. 30) were designed for the model of "
                          f"eq. 29, and this model's {names} {'differ' if len(differ) > 1 else 'differs'} from "
                          "eq. 29's; on it only the numerical check of eq. 14's stability vouches for them. Set "
                          "gains = 'design' to synthesise gains for this model", PaperGainsOnOtherModelWarning,
                          stacklevel=caller_stacklevel())

    def _weights_off_their_gains(self, file_weights: dict[str, float] | None = None) -> list[str]:
        """The weights given (rho1, rho2, mu) that the gains were not designed with.

        With ``gains = "file"``, those that differ from the design file's
        (``file_weights``, its rho1, rho2 and mu; None: every weight given),
        which are used instead. With ``gains = "paper"``, those that differ
        from the printed design's, rho1 = rho2 = 0.5 and mu = 1.2. Otherwise none.
        """
        est = self.estimator
        if est.gains == "file":
            return [name for name, value in est.given_weights.items()
                    if file_weights is None or not math.isclose(value, file_weights[name], rel_tol=1e-12)]
        if est.gains == "paper":
            return [name for name, value in est.weights.items() if value != paper_gains().weights[name]]
        return []

    def _warn_of_weights_off_their_gains(self, file_weights: dict[str, float] | None = None) -> None:
        """Warn of :meth:`_weights_off_their_gains`, each named with its value: not used with a design file whose
        own differ (:class:`UnusedSettingWarning`, naming the file's), used with gains designed for others with
        the printed gains (:class:`PaperGainsWithOtherWeightsWarning`)."""
        names = self._weights_off_their_gains(file_weights)
        if not names:
            return
        given = ", ".join(f"estimator.{name} = {setting_value(getattr(self.estimator, name))}" for name in names)
        if self.estimator.gains == "file":
            used = "" if file_weights is None else " (" + ", ".join(
                f"{name} = {file_weights[name]:g}" for name in names) + ")"
            warnings.warn(f"{given} not used: with gains = 'file' the design file's weights{used}, those its gains "
                          "were designed for, are used (leave the weights out, or give the file's)",
                          UnusedSettingWarning, stacklevel=caller_stacklevel())
        else:
            warnings.warn(f"{given} with {self._paper_gains_setting()}: {_printed_design()}; with other weights only "
                          "the numerical check of eq. 14's stability vouches for them. Set gains = 'design' to "
                          "synthesise gains for these weights", PaperGainsWithOtherWeightsWarning,
                          stacklevel=caller_stacklevel())

    def build_gains(self, model: LinearModel, topology: Topology) -> tuple[EstimatorGains, dict]:
        """Estimator gains as the ``estimator`` section says, and design info (if designed)."""
        est = self.estimator
        weights = est.weights
        if est.gains == "paper":
            misfit = self.paper_gains_misfit(model)
            if misfit:
                raise field_error(f"{misfit}; set gains = 'design' (synthesised at start), or 'inline' (K1..K4) "
                                  "or 'file' (from `wingwatch design --json`)")
            self._warn_of_paper_gains_on_another_model(model)
            self._warn_of_weights_off_their_gains()
            g = paper_gains()
            return EstimatorGains(g.K1, g.K2, g.K3, g.K4, **weights), {}
        if est.gains == "inline":
            return _named("estimator", lambda: EstimatorGains(est.K1, est.K2, est.K3, est.K4, **weights)), {}
        from wingwatch import design  # deferred: cvxpy is only needed when designing

        if est.gains == "poles":
            return _named("estimator", lambda: design.place_estimator_poles(
                model, [read_pole(pole) for pole in est.poles], rho1=weights["rho1"], mu=weights["mu"])), {}
        if est.gains == "file":
            path = self.design_file_path()
            gains = _named("estimator.file", lambda: design.load_design_file(path, for_laplacian=True))
            self._warn_of_weights_off_their_gains(gains.weights)
            return gains, {"design_file": str(path)}
        known = [option.name for option in dataclasses.fields(design.DesignOptions)]
        unknown = [name for name in est.design if name not in known]
        if unknown:
            raise field_error(f"estimator.design: unknown option(s) {', '.join(unknown)}; known: {', '.join(known)}")
        # only the weights given: DesignOptions' defaults are Table 2's, and a mu not given is told apart (its
        # MuScaleWarning)
        options = _named("estimator.design", lambda: design.DesignOptions(**{**est.given_weights, **est.design}))
        if options.pinned:
            raise field_error(f"estimator.design.pinned = true: {design.PINNED_NOT_SIMULATED}")
        try:  # a DesignError stays one: an infeasible design is a finding (a campaign records it), not a typo
            result = design.synthesize_gains(model, topology, options)
        except TopologyError as exc:  # a graph that no gains serve (cut off from the leader): the key that gives it
            raise field_error(f"topology.{self.topology.source}: {exc}") from None
        except design.UndetectableModelError as exc:  # no gains exist for this model, whatever the design's options
            raise field_error(f"estimator.gains: {exc}") from None
        except DesignError as exc:
            raise DesignError(f"estimator.design: {exc}") from None
        return result.gains, {"design_gamma": float(result.gamma), "design_options": options, "design_result": result}

    def build_control(self, n_agents: int) -> ControlSource:
        """The control source of the ``control`` section."""
        if self.control.source == "zero":
            if self.flight is not None:
                warnings.warn("the [flight] table is not used: control.source = 'zero' (set it to 'flight' to fly "
                              "the formation, or remove the table)", UnusedTableWarning, stacklevel=caller_stacklevel())
            return ZeroInput()
        from wingwatch.flight.config import FlightConfig

        config = _validated("flight", FlightConfig, self.flight or {})  # no table: every key's default
        return _named("flight", lambda: config.build(n_agents))

    def check_record(self, control: ControlSource) -> None:
        """Refuse (ScenarioError naming ``simulation.record``) a variable to record that ``control`` does not give:
        the flight layer's without it, those of collision handling without it."""
        given = RESULT_VARIABLES + tuple(control.extra_variables)
        absent = [name for name in self.simulation.record or () if name not in given]
        if absent:
            raise field_error(f"simulation.record: {', '.join(absent)} {'is' if len(absent) == 1 else 'are'} "
                              "recorded by the flight layer (control.source = \"flight\"; reward and "
                              "nearest_distance with [flight.collision]), which this scenario does not fly; it "
                              f"records {', '.join(given)}")

    def _warn_of_unrecorded(self, simulation: Simulation) -> None:
        """Warn (:class:`UnusedSettingWarning`) of the variables ``[simulation] record`` names that ``simulation``
        does not record (:data:`CONDITIONAL_VARIABLES`), and say so when it then records none at all.

        Not refused: a campaign can sweep the wind or the failures over a
        base scenario that records them.
        """
        recorded = simulation.recorded_channels()
        missing = [name for name in self.simulation.record or () if name not in recorded]
        if not missing:
            return
        named = ", ".join(f"{name} (recorded {CONDITIONAL_VARIABLES[name]})" for name in missing)
        nothing = ": the run records no trajectory variable at all, and its metrics and figures are skipped" \
            if not recorded else ""
        warnings.warn(f"simulation.record: {named} {'is' if len(missing) == 1 else 'are'} not recorded by this "
                      f"scenario{nothing}", UnusedSettingWarning, stacklevel=caller_stacklevel())

    def check_run_length(self) -> None:
        """Refuse, or warn about, what the run's duration or step makes meaningless.

        Refused: an empirical threshold's ``window`` longer than the run
        (its calibration runs, as long, hold no complete window); a health
        ``period`` longer than the run is refused when the scenario is
        validated (:meth:`HealthSection.check_period`).
        Warned (:class:`ShortRunWarning`; a campaign sweeping the duration
        makes such points): fault and actuator failure onsets and radio
        failure starts at or after the end, which never act, an RMS
        ``window`` longer than the run, which J never fills, and a ``confirm``
        above the run's evaluations (:meth:`_warn_of_unconfirmable_alarms`). Warned: what the
        step cannot resolve (:meth:`_warn_of_sampling`). The simulation built
        (:meth:`build`) does not warn of these again, in its own terms.
        """
        duration = self.simulation.duration
        end = f"simulation.duration = {duration:g} s"
        health = self.health
        if health is not None and health.enabled:
            window = health.evaluation_window
            given = f"health.window ({window:g} s{'' if health.window is not None else ', the default'})"
            if health.threshold != "peak" and window > duration:
                if health.threshold == "empirical":
                    raise field_error(f"{given} is longer than the run ({end}): the empirical "
                                      "threshold's calibration runs are as long, so they hold no complete window; "
                                      "shorten the window or lengthen the run")
                warnings.warn(f"{given} is longer than the run ({end}): J is never the RMS of a "
                              "whole window, only of the evaluations so far", ShortRunWarning,
                              stacklevel=caller_stacklevel())
            self._warn_of_unconfirmable_alarms(end)
        starts = [(e.onset, f"faults[{k}].onset = {e.onset:g} s") for k, e in enumerate(self.faults) if e.enabled]
        starts += [(e.onset, f"actuator_failures[{k}].onset = {e.onset:g} s")
                   for k, e in enumerate(self.actuator_failures) if e.enabled]
        starts += [(e.start, f"communication_failures[{k}].start = {e.start:g} s")
                   for k, e in enumerate(self.communication_failures) if e.enabled]
        warn_of_late_starts(starts, duration, "simulation.duration")
        self._warn_of_sampling()

    def _warn_of_unconfirmable_alarms(self, end: str) -> None:
        """Warn (:class:`ShortRunWarning`) of a ``health.confirm`` above the monitor's evaluations in the run (one
        every ``period`` s from t = period on): no alarm can be confirmed. ``end``: the run's duration, as told."""
        health = self.health
        evaluations = supervisor_instants(self.simulation.duration, health.period)
        if health.confirm > evaluations:
            default = "" if "confirm" in health.model_fields_set else " (the default)"
            warnings.warn(f"health.confirm = {health.confirm}{default} is more than the {evaluations} evaluations of "
                          f"the run ({end}, health.period = {health.period:g} s): no alarm can be confirmed, so the "
                          "monitor never raises one; lower confirm or lengthen the run", ShortRunWarning,
                          stacklevel=caller_stacklevel())

    def _warn_of_sampling(self) -> None:
        """Warn of what the step ``simulation.dt`` cannot resolve as the scenario gives it.

        :class:`AliasedSignalWarning`: a sinusoidal fault's
        ``angular_frequency`` at or above the Nyquist rate pi / dt, and the
        wind's ``gust_frequency_hz`` at or above 1 / (2 dt).
        :class:`SamplePeriodWarning`: a held random factor's ``sample_period``
        (damage, wind) shorter than dt or no whole number of steps.
        """
        dt = self.simulation.dt
        for k, entry in enumerate(self.faults):
            if entry.enabled and entry.kind == "sinusoid":
                warn_if_aliased(f"faults[{k}].angular_frequency", entry.angular_frequency, "rad/s", "sinusoid", dt,
                                "simulation.dt")
        for name in ("damage", "wind"):
            table = getattr(self.disturbances, name)
            if table is not None and table.enabled:
                warn_of_sample_period(f"disturbances.{name}.sample_period", table.sample_period, dt, "simulation.dt")
        wind = self.disturbances.wind
        if wind is not None and wind.enabled:
            warn_if_aliased("disturbances.wind.gust_frequency_hz", wind.gust_frequency_hz, "Hz", "gust", dt,
                            "simulation.dt")

    def build(self, supervisors: list[Supervisor] | None = None, supervisor_period: float | None = None) -> Simulation:
        """Construct the runnable simulation (validates everything that needs the model).

        Parameters
        ----------
        supervisors : list of Supervisor, optional
            Called in place of the scenario's own (health monitor, collision
            supervisor), which are then not built: the empirical threshold's
            calibration runs carry a :class:`~wingwatch.health.FaultEstimateSampler` alone.
        supervisor_period : float, optional
            Their period (s), a whole number of steps dt; default ``health.period``
            (:attr:`supervisor_period`).
        """
        self.check_run_length()
        model = self.build_model()
        topology = self.build_topology()
        self.check_references(model, topology)
        gains, info = self.build_gains(model, topology)
        estimator = _named("estimator", lambda: IntermediateEstimator(model, gains))
        schedule: dict[int, list] = {}
        names: dict[int, list[str]] = {}  # each signal's key, for the warnings that name it
        for k, entry in enumerate(self.faults):
            if entry.enabled:
                agent = self.agent_index(entry.agent, f"faults[{k}]", topology)
                schedule.setdefault(agent, []).append((entry.channel, _named(f"faults[{k}]", entry.signal)))
                names.setdefault(agent, []).append(f"faults[{k}]")
        faults = _named("faults", lambda: FaultSchedule(topology.n_agents, model.n_faults, schedule, names))
        failures: dict[int, list[ActuatorFailure]] = {}
        for k, entry in enumerate(self.actuator_failures):
            if entry.enabled:
                agent = self.agent_index(entry.agent, f"actuator_failures[{k}]", topology)
                for setting in entry.unused_settings():
                    warnings.warn(f"actuator_failures[{k}]: {setting}", UnusedSettingWarning,
                                  stacklevel=caller_stacklevel())
                failures.setdefault(agent, []).append(_named(f"actuator_failures[{k}]", lambda e=entry: ActuatorFailure(
                    e.kind, e.onset, *e.read_settings(), e.channel)))
        damage_cfg, wind_cfg = self.disturbances.damage, self.disturbances.wind
        damage = None if damage_cfg is None or not damage_cfg.enabled else _named(
            "disturbances.damage", lambda: ComponentDamage(**damage_cfg.model_dump(exclude={"enabled"})))
        wind = None if wind_cfg is None or not wind_cfg.enabled else _named(
            "disturbances.wind", lambda: WindModel(**wind_cfg.model_dump(exclude={"enabled"})))
        disturbances = _named("disturbances", lambda: DisturbanceModel(model.n_disturbances, damage, wind))
        control = self.build_control(topology.n_agents)
        self.check_record(control)
        options = info.pop("design_options", None)
        certificate = info.pop("design_result", None)
        if "design_file" in info:  # its stored region certifies the file's gains on graphs of any size
            from wingwatch.design import load_design_certificate

            certificate = _named("estimator.file", lambda: load_design_certificate(info["design_file"], estimator))
        attrs = {"scenario_name": self.name, "scenario": self.stored_text(),
                 "description": self.description, **info}
        communication = {k: _named(f"communication_failures[{k}]", lambda e=entry, k=k: CommunicationFailure(
            self.agent_index(e.agent, f"communication_failures[{k}]", topology), e.kind, e.start,
            math.inf if e.end is None else e.end, e.leave))
            for k, entry in enumerate(self.communication_failures) if entry.enabled}
        warn_of_planned_graph_changes(communication, topology, self.reconfiguration.rewire, SCENARIO_TERMS)
        guard = _named("reconfiguration", lambda: self.build_gain_guard(estimator, topology, info, options,
                                                                         certificate))
        if supervisors is None:
            supervisors = self.build_supervisors(estimator, topology, disturbances)
        if supervisor_period is None:
            supervisor_period = self.supervisor_period or DEFAULT_SUPERVISOR_PERIOD
        sim = self.simulation
        simulation = _named("simulation", lambda: Simulation(
            estimator, topology, faults, disturbances, failures, control, duration=sim.duration, dt=sim.dt,
            record_dt=sim.record_dt, seed=self.seed, estimator_input=sim.estimator_input,
            initial_state=None if self.initial_state is None else np.asarray(self.initial_state, dtype=float),
            attrs=attrs, communication=list(communication.values()), supervisors=supervisors,
            supervisor_period=supervisor_period, rewire=self.reconfiguration.rewire, gain_guard=guard,
            time_grid_checked=True, graph_changes_checked=True, record=sim.record, record_agents=sim.record_agents))
        self._warn_of_unrecorded(simulation)
        return simulation

    def build_gain_guard(self, estimator: IntermediateEstimator, topology: Topology, info: dict,
                         options, certificate=None) -> GainGuard:
        """The re-verification policy of the ``reconfiguration`` section.

        Designed gains are redesigned for the new graph's spectrum. Placed
        poles (``gains = "poles"``) need no redesign: their estimator is the
        decentralised one (rho2 = 0), every graph mode is the placed matrix
        A1 - rho1 [K1; K3] C1, and re-placing the poles gives the same gains
        on any graph; ``on_uncertified = "redesign"`` is accepted and said to
        have nothing to do (:class:`UnusedSettingWarning`).
        """
        section = self.reconfiguration
        redesign = None if options is None else functools.partial(_redesigned_gains, estimator.model, options)
        if self.estimator.gains == "poles":
            redesign = functools.partial(_placed_gains_again, estimator.gains)
            if section.on_uncertified == "redesign":
                warnings.warn(PLACED_POLES_NEED_NO_REDESIGN, UnusedSettingWarning, stacklevel=caller_stacklevel())
        return GainGuard(estimator, topology, section.on_uncertified, section.tolerance,
                         certified_gamma=info.get("design_gamma"), redesign=redesign, certificate=certificate)

    def build_supervisors(self, estimator: IntermediateEstimator, topology: Topology,
                          disturbances: DisturbanceModel) -> list:
        """The collision supervisor and health monitor the scenario asks for, in the order they act at an instant."""
        supervisors = []
        monitor = None
        if self.health is not None and self.health.enabled:
            _warn_of_unused("health", self.health.unused_settings(topology.n_agents))
            threshold = _named("health", lambda: self.build_threshold(estimator, topology, disturbances))
            compensable = self._compensable_agents(topology) if self.health.accommodate else None
            # no period of its own: it evaluates at the simulation's supervisor_period (health.period), whatever a
            # copy of the simulation (dataclasses.replace) is given
            monitor = _named("health", lambda: HealthMonitor(
                threshold, confirm=self.health.confirm, accommodate=self.health.accommodate,
                crosstalk_fraction=self.health.crosstalk_fraction, topology=topology, compensable=compensable,
                common_cause_agents=self.health.common_cause_agents))
            supervisors.append(monitor)  # the simulation warns of faults below its J_th (HealthMonitor.advise)
            if self.health.accommodate and (rest := uncancellable_fault_fraction(estimator.model)) > 1e-9:
                warnings.warn(f"health.accommodate: {rest:.0%} of the fault channel F lies outside the range of B "
                              "(||(I - B B^+) F|| / ||F||), so the command correction B^+ F f_hat cancels only the "
                              "rest of each fault", PartialAccommodationWarning, stacklevel=caller_stacklevel())
            if self.health.accommodate:
                self._warn_of_command_ignoring_failures(topology)
        if self.collisions is not None and self.collisions.enabled:
            if self.control.source != "flight":
                raise field_error("collisions: collision handling needs control.source = 'flight'")
            if not (self.flight or {}).get("collision", {}).get("enabled", False):
                raise field_error("collisions: contacts are detected by the flight layer; "
                                  "add [flight.collision] with enabled = true (avoidance_gain = 0 to detect only)")
            # first: a collision reported at an instant marks the UAV (or makes it leave) in the health timeline of
            # that instant, not of the next one
            supervisors.insert(0, CollisionMonitor(self.collisions.damaged, monitor))
        return supervisors

    def _compensable_agents(self, topology: Topology) -> np.ndarray | None:
        """(N,) bool: the UAVs accommodation may correct; None (all of them) unless the flight layer flies u.

        Under ``control.source = "flight"`` an additive fault (``[[faults]]``,
        through F) enters eq. 3 only and never the flown aircraft
        (docs/flight.md, section 6), while an actuator failure acts on the
        flown input. The estimate f_hat of a UAV with an additive fault holds
        it, and no monitor can tell that part from an actuator's: subtracting
        B^+ F f_hat from its flight command would push the aircraft off its
        slot by the fault it does not feel. Such UAVs are left out, with an
        :class:`UnflownFaultAccommodationWarning` naming them and why.
        """
        if self.control.source != "flight":
            return None
        additive = {}
        for k, entry in enumerate(self.faults):
            if entry.enabled and entry.onset < self.simulation.duration:
                additive.setdefault(self.agent_index(entry.agent, f"faults[{k}]", topology), []).append(f"faults[{k}]")
        if not additive:
            return None
        names = ", ".join(f"{topology.labels[agent]} ({', '.join(entries)})"
                          for agent, entries in sorted(additive.items()))
        warnings.warn(f"health.accommodate = true with control.source = 'flight': the additive faults of {names} enter "
                      "eq. 3 through F and never the flown aircraft, so correcting the flight command by "
                      "B^+ F f_hat would push it off its slot by the fault; these UAVs are detected but not "
                      "accommodated (an actuator failure of theirs, mixed into the same estimate, is left "
                      "uncompensated too)", UnflownFaultAccommodationWarning, stacklevel=caller_stacklevel())
        compensable = np.ones(topology.n_agents, dtype=bool)
        compensable[list(additive)] = False
        return compensable

    def _warn_of_command_ignoring_failures(self, topology: Topology) -> None:
        """Warn (:class:`IneffectiveAccommodationWarning`) of accommodating through actuators that ignore commands."""
        ignoring = []
        for k, entry in enumerate(self.actuator_failures):
            if entry.enabled and entry.kind in COMMAND_IGNORING_KINDS:
                agent = self.agent_index(entry.agent, f"actuator_failures[{k}]", topology)
                ignoring.append(f"actuator_failures[{k}] ({topology.labels[agent]}, {entry.kind})")
        if ignoring:
            warnings.warn(f"health.accommodate = true with {', '.join(ignoring)}: from its onset such an actuator's "
                          "output does not depend on the command, so the correction B^+ F f_hat cannot act through "
                          "it and only winds the command up (to the flight layer's saturation); accommodation "
                          "can compensate a loss_of_effectiveness, or act through the other inputs",
                          IneffectiveAccommodationWarning, stacklevel=caller_stacklevel())

    def build_threshold(self, estimator: IntermediateEstimator, topology: Topology,
                        disturbances: DisturbanceModel) -> DetectionThreshold:
        """The detection threshold of the ``health`` section."""
        health = self.health
        if health.threshold == "empirical":
            calm = self.with_overrides(faults=[], actuator_failures=[], communication_failures=[], health=None,
                                       collisions=None)
            runs = DEFAULT_CALIBRATION_RUNS if health.calibration_runs is None else health.calibration_runs
            sampler = FaultEstimateSampler()  # f_hat at the monitor's instants, whatever record_dt
            calibration = calm.build(supervisors=[sampler], supervisor_period=health.period)
            calibration.run(CALIBRATION_FIRST_RUN + np.arange(runs), variables=())
            return DetectionThreshold.empirical(sampler.samples(), health.period, health.evaluation_window,
                                                margin=health.margin, estimator=estimator, topology=topology,
                                                disturbances=disturbances)
        bound, derived_from = health.disturbance_bound, None  # a bound given holds whatever the disturbances
        if bound == "auto":
            bound, derived_from = disturbance_bound(disturbances, health.threshold), disturbances
        try:
            return DetectionThreshold.from_error_system(graph_error_system(estimator, topology)[0], bound,
                                                        health.threshold, health.evaluation_window, health.margin,
                                                        topology, derived_from)
        except DesignError as exc:  # an error system that is not Hurwitz: say if the weights are not the gains'
            if self.estimator.gains != "paper" or not self._weights_off_their_gains():
                raise
            raise DesignError(f"{exc}; {_printed_design()}") from None

    def to_toml(self) -> str:
        """The scenario as TOML text that :func:`load_scenario` reads back to this scenario (stored in the results
        when it differs from its file's text, or has none).

        The settings given (in the file, or changed by :meth:`with_overrides`)
        are written, those left at their defaults are not, so that reading
        the text back sets the same ones (and messages that say "the default"
        say it of the same settings); saved to a file, ``wingwatch run FILE``
        simulates the same runs, bit for bit. Comment lines first say where it
        comes from. A design file (``estimator.file``) given relative to the
        scenario file's folder stays relative: the text saved elsewhere needs
        it there too.
        """
        changes = self._changes_text() or "the settings changed since (wingwatch run --seed, say)"
        header = f"scenario {self.name!r} as simulated, written by wingwatch from its validated settings" + (
            f"\nbased on {self.source_file}, with {changes}" if self.source_file else "")
        return toml_text(self.model_dump(mode="json", exclude_unset=True), header=header)

    def stored_text(self) -> str:
        """The scenario's text as the files wingwatch writes keep it (results' and a campaign's attribute
        ``scenario``): its file's text, as written, where the scenario is the file's unchanged; else
        :meth:`to_toml`. Either, saved to a file, runs the same simulation."""
        return self.source_text or self.to_toml()

    def with_overrides(self, **changes) -> "Scenario":
        """A copy with top-level fields replaced (for example ``seed``), re-validated.

        A table given replaces the scenario's whole table, whose other
        settings then take their defaults: ``simulation={"duration": 2.0}``
        records every 0.1 s, the default, whatever ``record_dt`` the file
        gives (a table chooses among alternatives, a topology's ``preset``
        or ``family``, so it is not merged). To change one setting and keep
        the others, give the table with it changed:
        ``simulation=scenario.simulation.model_dump() | {"duration": 2.0}``.

        The copy keeps its file's text only if the changes leave the scenario
        as the file gives it: else the results would carry a text that
        differs from what was simulated (the seed of ``wingwatch run
        --seed``, a campaign's swept values), and they carry the copy's TOML
        rendering instead (:meth:`to_toml`). The settings the file gives
        (and ``changes``) stay the copy's given settings, the others its
        defaults. The copy's :meth:`to_toml` names the changes (``seed = 7``) in its header.
        """
        original = self.model_dump()
        changed = parse_scenario({**self.model_dump(exclude_unset=True), **changes}, source_dir=self.source_dir
                                 ).model_copy(update={"source_file": self.source_file})
        now = changed.model_dump()
        if now == original:
            return changed.model_copy(update={"source_text": self.source_text, "changed_since": self.changed_since})
        named = [key for key in changes if now.get(key) != original.get(key) and key not in self.changed_since]
        return changed.model_copy(update={"changed_since": (*self.changed_since, *named)})

    def _changes_text(self) -> str:
        """The settings :meth:`with_overrides` changed since the file, as ``seed = 7 changed since`` (a table as
        ``[estimator]``), for :meth:`to_toml`'s header; empty where none are known."""
        values = self.model_dump(mode="json")
        named = [f"[{key}]" if isinstance(values.get(key), (dict, list)) else f"{key} = {json.dumps(values.get(key))}"
                 for key in self.changed_since]
        return f"{', '.join(named)} changed since" if named else ""


def _printed_design() -> str:
    """What the printed gains were designed with, for messages."""
    return f"the printed gains (eq. 30) were designed for {paper_gains().weights_text()} (Table 2)"


def _redesigned_gains(model: LinearModel, options, topologies: list[Topology]) -> EstimatorGains:
    """Gains designed with ``options`` for the spectra of ``topologies`` (a reconfigured graph's ``redesign``)."""
    from wingwatch import design

    values = np.concatenate([t.laplacian_eigenvalues() for t in topologies])
    region = (design.SpectrumRegion.interval(float(values.real.min()), float(values.real.max()))
              if np.allclose(values.imag, 0) else design.SpectrumRegion.polygon(values))
    return design.synthesize_gains(model, region, options).gains


#: Why ``on_uncertified = "redesign"`` has nothing to do with ``gains = "poles"``.
PLACED_POLES_NEED_NO_REDESIGN = (
    "reconfiguration.on_uncertified = 'redesign' has nothing to do with estimator.gains = 'poles': the placed gains "
    "are the decentralised estimator's (rho2 = 0), so every graph mode is the placed A1 - rho1 [K1; K3] C1 and the "
    "poles hold whatever the graph; a departure re-verifies them (gains_reverified) and re-placing would give the "
    "same gains. Leave on_uncertified out (or 'stop') to silence this")


def _placed_gains_again(gains: EstimatorGains, topologies: list[Topology]) -> EstimatorGains:
    """The placed ``gains`` themselves, as the ``redesign`` of ``gains = "poles"`` for ``topologies``: the
    placement fixes the poles of one UAV's error dynamics, which the graph does not enter (rho2 = 0)."""
    return gains


def _warn_of_unused(section: str, settings: list[str]) -> None:
    """Warn (:class:`UnusedSettingWarning`) of each of a section's ``settings`` that nothing reads (with why)."""
    for setting in settings:
        warnings.warn(f"{section}.{setting} is not used", UnusedSettingWarning, stacklevel=caller_stacklevel())


#: How the warnings of the planned radio failures (:func:`~wingwatch.reconfigure.warn_of_planned_graph_changes`)
#: name a scenario file's keys.
SCENARIO_TERMS = ScheduleTerms("communication_failures", "reconfiguration.rewire", "[topology]")

#: The first line of every error of a scenario's fields, above one ``field: what is wrong`` a line.
INVALID_SCENARIO = "invalid scenario:"


def invalid_scenario(lines) -> str:
    """The message of errors of a scenario's fields, each line of ``lines`` naming its field (``faults[1].agent:
    unknown agent '2' ...``): :data:`INVALID_SCENARIO` above them, indented.

    The one format of such errors, whether found when the file is
    validated (:func:`_format_validation`) or when the scenario is built
    (:func:`field_error`), as docs/scenarios.md shows.

    Examples
    --------
    >>> print(invalid_scenario(["simulation.dt: Input should be greater than 0", "faults[1].onset: ..."]))
    invalid scenario:
      simulation.dt: Input should be greater than 0
      faults[1].onset: ...
    """
    return INVALID_SCENARIO + "\n  " + "\n  ".join(lines)


def field_error(line: str) -> ScenarioError:
    """The ScenarioError of one field found wrong when the scenario is built: ``line`` names it
    (``faults[1].channel: ...``) and says what is wrong, told as :func:`invalid_scenario` tells them all."""
    return ScenarioError(invalid_scenario([line]))


def _named(where: str, build):
    """Call ``build()``; re-raise wingwatch errors as a :func:`field_error` of the scenario field ``where``
    (``faults[0]``), unless they name it (or one inside it) already."""
    try:
        return build()
    except ScenarioError as exc:
        if str(exc).startswith(INVALID_SCENARIO):
            raise
        raise field_error(str(exc) if str(exc).startswith(where) else f"{where}: {exc}") from None
    except WingwatchError as exc:
        raise field_error(f"{where}: {exc}") from None


def _validated(where: str, model_type, data):
    try:
        return model_type.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_validation(exc, model_type, prefix=where,
                                               top_level_keys=_top_level_keys())) from None


#: Names pydantic gives the members of a union in an error's location; they are not fields.
_UNION_MEMBERS = {"int", "str", "float", "bool", "list", "dict", "none"}

#: What an extra key inside a table that is a top-level key is told: TOML puts every key after a [table]
#: header into that table.
TOP_LEVEL_HINT = "top-level keys must come before the first [table]"


def _top_level_keys() -> set[str]:
    """The keys a scenario file gives at its top level (``name``, ``seed``, ``initial_state``, the tables)."""
    return {name for name, field in Scenario.model_fields.items() if not field.exclude}


def _error_location(error: dict, prefix: str) -> list[str]:
    """The dotted path of a pydantic error's location, as parts (``faults[1]``, ``amplitude``).

    The setting of a :func:`~wingwatch.sections.setting_error` ends it.
    """
    parts = [prefix] if prefix else []
    for loc in error["loc"]:
        tag = str(loc)
        if isinstance(loc, int):
            parts[-1:] = [f"{parts[-1]}[{loc}]"] if parts else [f"[{loc}]"]
        elif (tag in FAULT_KINDS or tag.startswith("function-") or "[" in tag
              or tag in _UNION_MEMBERS):
            continue
        else:
            parts.append(tag)
    if error["type"] == SETTING_ERROR:
        parts.append(error["ctx"]["setting"])
    return parts


def _entry_kinds() -> dict[str, tuple[str, ...]]:
    """The kinds each list of entries takes, by its key: ``faults`` (the members of the discriminated union
    :data:`FaultEntry`), ``actuator_failures`` and ``communication_failures`` (their ``kind`` Literal)."""
    return {"faults": FAULT_KINDS,
            "actuator_failures": get_args(ActuatorFailureEntry.model_fields["kind"].annotation),
            "communication_failures": get_args(CommunicationFailureEntry.model_fields["kind"].annotation)}


#: What a missing kind is told, after its field (``faults[0].kind``): a sentence, not ``field: message``.
KIND_REQUIRED = "is required: one of "


def _kind_problem(error: dict) -> str | None:
    """What is wrong with an entry's kind, in the file's terms, or None when the error is not of one.

    Pydantic says "Unable to extract tag using discriminator 'kind'" of a
    fault without ``kind`` (and "Field required" of a failure without
    one): the message names the key and the kinds it takes instead.
    """
    loc, kinds = error["loc"], _entry_kinds()
    if not (len(loc) >= 2 and loc[0] in kinds and isinstance(loc[1], int)):
        return None
    choices = ", ".join(kinds[loc[0]])
    if error["type"] == "union_tag_not_found" and len(loc) == 2 or error["type"] == "missing" and loc[2:] == ("kind",):
        return KIND_REQUIRED + choices
    if error["type"] == "union_tag_invalid" and len(loc) == 2:
        return f"{error['ctx']['tag']!r} is not one of {choices}"
    return None


def _tables_of(model: type[BaseModel]) -> dict[str, list[type[BaseModel]]]:
    """The fields of ``model`` that are tables (``simulation``) or arrays of tables (``faults``), by name: the
    models of their tables (one per kind of a union of kinds)."""
    tables = {}
    for name, field in model.model_fields.items():
        kinds = [field.annotation, *schema_members(field_type(field.annotation, 0))]
        found = [table for table in map(table_model, kinds) if table is not None]
        if found and not field.exclude:
            tables[name] = found
    return tables


def _is_array(model: type[BaseModel], name: str) -> bool:
    """Whether the field ``name`` of ``model`` is an array (of tables, for a table's field)."""
    field = model.model_fields.get(name)
    return field is not None and any(get_origin(member) in (list, tuple) for member in schema_members(field.annotation))


def _misplaced_key(error: dict, model: type[BaseModel]) -> str | None:
    """For an unknown top-level key that a table of ``model`` has (``runs``: ``[simulation] runs``), where it
    belongs; None otherwise."""
    if error["type"] != "extra_forbidden" or len(error["loc"]) != 1:
        return None
    key = error["loc"][0]
    homes = [f"[[{name}]]" if _is_array(model, name) else f"[{name}]" for name, tables in _tables_of(model).items()
             if any(key in table.model_fields for table in tables)]
    return f"a key of {' or '.join(homes)}: write it under that table" if homes else None


def _array_of_tables_hint(error: dict, model: type[BaseModel]) -> str | None:
    """For an array of tables written as one table (``[faults]`` for ``[[faults]]``), how to write it; None
    otherwise."""
    loc = error["loc"]
    if error["type"] != "list_type" or len(loc) != 1 or not isinstance(error.get("input"), dict):
        return None
    if not _is_array(model, loc[0]):
        return None
    return f"an array of tables: write each entry under its own [[{loc[0]}]] (two brackets), not [{loc[0]}]"


def _format_validation(exc: ValidationError, model: type[BaseModel], prefix: str = "",
                       top_level_keys=frozenset()) -> str:
    """One line per field of the error of validating the table ``model``: its dotted path
    (``faults[1].amplitude``) and what is wrong (only that for the file; :func:`~wingwatch.sections.error_message`:
    an unknown key with the keys of its table and the closest of them).

    The alternatives of a union (``agent``: an index or a label) are told
    on one line, joined by "or". An unknown key inside a table that is one
    of ``top_level_keys`` is told :data:`TOP_LEVEL_HINT`. A missing or unknown
    kind of an entry is told with the kinds it takes (:func:`_kind_problem`).
    """
    messages: dict[str, list[str]] = {}
    for error in exc.errors():
        parts = _error_location(error, prefix)
        top_level = error["type"] == "extra_forbidden" and len(parts) > 1 and parts[-1] in top_level_keys
        note = f"{parts[-1]} is a top-level key: {TOP_LEVEL_HINT}" if top_level else _misplaced_key(error, model)
        text = _array_of_tables_hint(error, model) or error_message(error, model, note)
        if not prefix and (kind := _kind_problem(error)):
            text, parts = kind, parts if parts[-1] == "kind" else [*parts, "kind"]
        messages.setdefault(".".join(parts), []).append(text)
    lines = []
    for field, texts in messages.items():
        told = " or ".join(dict.fromkeys(texts))
        between = " " if told.startswith(KIND_REQUIRED) else ": "
        lines.append(f"{field}{between}{told}" if field else told)  # an error of the whole file has no key to name
    return invalid_scenario(lines)


#: A campaign file's key that names its base scenario: no scenario file has it.
CAMPAIGN_BASE_KEY = "scenario"


def parse_scenario(data: dict, source_text: str = "", source_dir: str = ".") -> Scenario:
    """Validate a scenario given as a dict (as read from TOML).

    A campaign file given as a scenario (it names a base ``scenario``) is
    told so in one line, instead of an unknown key for each of its keys.
    """
    if isinstance(data, dict) and CAMPAIGN_BASE_KEY in data:
        raise ScenarioError(f"this is a campaign file (its {CAMPAIGN_BASE_KEY} = {data[CAMPAIGN_BASE_KEY]!r} names "
                            "the base scenario), not a scenario: check it with 'wingwatch campaign check', run it "
                            "with 'wingwatch campaign run'")
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_validation(exc, Scenario, top_level_keys=_top_level_keys())) from None
    if scenario.flight is not None:  # checked whatever the control source, so that a misspelt key is never ignored
        from wingwatch.flight.config import FlightConfig

        _validated("flight", FlightConfig, scenario.flight)
    return scenario.model_copy(update={"source_text": source_text, "source_dir": source_dir})


def builtin_scenario_path(name: str) -> Path:
    """Path of a scenario shipped with wingwatch (``paper_no_wind``, ``paper_wind``, ...)."""
    return packaged_file("scenarios", name, "scenario")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (or a built-in name).

    Its errors start with the file's path as given (``studies/typo.toml:
    invalid scenario: ...``), or ``built-in scenario NAME``; the scenario
    keeps that label (``source_file``) for the errors of building it
    (``wingwatch check`` and ``run`` name the file for those too).
    """
    data, text, resolved = read_toml(path, "scenario", BUILTIN_SCENARIOS, builtin_scenario_path)
    label = file_label(path, "scenario", BUILTIN_SCENARIOS)
    with naming_file(label):
        scenario = parse_scenario(data, source_text=text, source_dir=str(resolved.parent))
    return scenario.model_copy(update={"source_file": label})
