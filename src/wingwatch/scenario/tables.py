"""The tables of a scenario file, each validated on its own (pydantic :class:`~wingwatch.sections.Section` models).

``[simulation]``, ``[model]``, ``[topology]``, ``[estimator]``, each kind of
``[[faults]]``, ``[[actuator_failures]]``, ``[disturbances]`` (damage and
wind), ``[[communication_failures]]``, ``[reconfiguration]``, ``[health]``,
``[collisions]`` and ``[control]``, with the defaults a file may leave out.
A table checks what it can alone and locates its errors at its setting
(``topology.n_agents: ...``). Apart from the
:class:`~wingwatch.scenario.build.Scenario` that holds them: it checks what
needs several tables or the built model (an agent of the graph, a channel
of the model) and builds the runtime objects, while a table is what a file
writes, with no knowledge of the others.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Annotated, Any, Literal, Union, get_args

from pydantic import AfterValidator, Field, StrictInt, StrictStr, field_validator, model_validator

from wingwatch.actuators import FAILURE_SETTINGS, check_failure_settings, unused_failure_settings
from wingwatch.errors import ScenarioError, TopologyError, caller_stacklevel
from wingwatch.formatting import setting_value
from wingwatch.model import CHANNEL_VECTORS, LinearModel
from wingwatch.presets import paper_model
from wingwatch.scenario.warning_classes import RenamedKeyWarning
from wingwatch.sections import Section, setting_error
from wingwatch.signals import Exponential, Ramp, Sinusoid, Step, ramp_limit_problem
from wingwatch.simulate import RESULT_VARIABLES, check_record_period, check_step_count
from wingwatch.timing import whole_multiple
from wingwatch.topology import (FAMILY_MINIMUM, GraphFamily, Topology, agent_indices, default_labels,
                                largest_mean_degree)
from wingwatch.values import is_index, is_number, magnitude_problem, read_pole

__all__ = ["Matrix", "AgentRef", "SimulationSection", "CONDITIONAL_VARIABLES", "recordable_variables",
           "MODEL_LABEL_KEYS", "ModelSection", "DEFAULT_MEAN_DEGREE", "TOPOLOGY_PRESETS", "TopologySection",
           "WEIGHT_DEFAULTS", "Pole", "EstimatorSection", "StepFault", "ExponentialFault", "SinusoidFault",
           "RampFault", "FaultEntry", "FAULT_KINDS", "RENAMED_FAULT_KEYS", "ActuatorFailureEntry", "DamageSection",
           "WindSection", "DisturbanceSection", "CommunicationFailureEntry", "ReconfigurationSection",
           "DEFAULT_WINDOW", "DEFAULT_CALIBRATION_RUNS", "off_the_time_grid", "HealthSection", "CollisionSection",
           "ControlSection", "renamed_fault_keys"]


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
    """What every ``[[faults]]`` entry has: the UAV, its fault channel, the onset (s) and a switch."""

    agent: AgentRef = Field(description="agent index (0 = leader) or label (L, F1, ...)")
    channel: int = Field(0, ge=0)
    onset: float = Field(0.0, ge=0, description="s")
    enabled: bool = True


class StepFault(_FaultBase):
    """A step of ``amplitude`` (fault units) from ``onset`` on (:class:`~wingwatch.signals.Step`)."""

    kind: Literal["step"]
    amplitude: float

    def signal(self):
        return Step(self.amplitude, self.onset)


class ExponentialFault(_FaultBase):
    """``amplitude`` exp(-``rate_constant`` (t - t_ref)) from ``onset`` on, t_ref set by ``time_origin``
    (:class:`~wingwatch.signals.Exponential`)."""

    kind: Literal["exponential"]
    amplitude: float
    rate_constant: float = Field(description="decay rate constant, 1/s (Exponential.rate_constant)")
    time_origin: Literal["absolute", "onset"] = "absolute"

    def signal(self):
        return Exponential(self.amplitude, self.rate_constant, self.onset, self.time_origin)


class SinusoidFault(_FaultBase):
    """``amplitude`` cos(``angular_frequency`` (t - t_ref) + ``phase``) from ``onset`` on, t_ref set by
    ``time_origin`` (:class:`~wingwatch.signals.Sinusoid`)."""

    kind: Literal["sinusoid"]
    amplitude: float
    angular_frequency: float = Field(description="rad/s")
    phase: float = Field(0.0, description="rad; 0 gives a cosine")
    time_origin: Literal["absolute", "onset"] = "absolute"

    def signal(self):
        return Sinusoid(self.amplitude, self.angular_frequency, self.phase, self.onset, self.time_origin)


class RampFault(_FaultBase):
    """A ramp of ``slope`` (fault units per s) from ``onset`` on, held at ``limit`` once it reaches it
    (:class:`~wingwatch.signals.Ramp`)."""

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


def renamed_fault_keys(k: int, entry):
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
    """``[disturbances]``: the component damage and the wind (Section 2.2.2 (2) and (5)); either may be left out."""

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
