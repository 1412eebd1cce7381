"""The :class:`Scenario`: a scenario file's tables checked together, and built into a runnable
:class:`~wingwatch.simulate.Simulation`.

It holds the tables (:mod:`~wingwatch.scenario.tables`) and checks what
needs several of them or the built model (an agent of the graph, a channel
of the model, the supervisors' period on the time grid); it builds the
model, the graph, the gains (designed, placed or read), the faults, the
disturbances, the control source and the supervisors, warning of what they
leave unused; and it writes itself back as TOML. :func:`parse_scenario`,
which validates a dict into a Scenario, is here too, as
:meth:`Scenario.with_overrides` re-validates through it. Apart from the
tables, which know nothing of one another, and from the reading of files
(:mod:`~wingwatch.scenario.files`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from wingwatch.actuators import COMMAND_IGNORING_KINDS, ActuatorFailure
from wingwatch.collisions import CollisionMonitor
from wingwatch.comms import CommunicationFailure
from wingwatch.errors import DesignError, ScenarioError, TopologyError, UnusedSettingWarning, caller_stacklevel
from wingwatch.estimator import EstimatorGains, IntermediateEstimator
from wingwatch.formatting import and_listed, setting_value
from wingwatch.health import (DetectionThreshold, FaultEstimateSampler, HealthMonitor, PartialAccommodationWarning,
                              disturbance_bound, uncancellable_fault_fraction)
from wingwatch.inputs import FORMATION_NEEDS_THE_LEADER, ControlSource, ZeroInput
from wingwatch.model import LinearModel
from wingwatch.presets import paper_gains, paper_model_differences
from wingwatch.reconfigure import ScheduleTerms, warn_of_planned_graph_changes
from wingwatch.scenario.field_errors import build_field, field_error, format_validation_error
from wingwatch.scenario.tables import (CONDITIONAL_VARIABLES, DEFAULT_CALIBRATION_RUNS, ActuatorFailureEntry,
                                       CollisionSection, CommunicationFailureEntry, ControlSection,
                                       DisturbanceSection, EstimatorSection, FaultEntry, HealthSection, Matrix,
                                       ModelSection, ReconfigurationSection, SimulationSection, TopologySection,
                                       off_the_time_grid, renamed_fault_keys)
from wingwatch.scenario.warning_classes import (IneffectiveAccommodationWarning, PaperGainsOnOtherModelWarning,
                                                PaperGainsWithOtherWeightsWarning, UnflownFaultAccommodationWarning,
                                                UnusedTableWarning)
from wingwatch.sections import Section, setting_error
from wingwatch.signals import ComponentDamage, DisturbanceModel, FaultSchedule, WindModel
from wingwatch.simulate import RESULT_VARIABLES, Simulation
from wingwatch.supervision import GainGuard, Supervisor, graph_error_system
from wingwatch.timing import (ShortRunWarning, supervisor_instants, warn_if_aliased, warn_of_late_starts,
                              warn_of_sample_period, whole_multiple)
from wingwatch.tomlfiles import toml_text
from wingwatch.topology import Topology, agent_index
from wingwatch.values import read_pole

__all__ = ["Scenario", "parse_scenario", "CALIBRATION_FIRST_RUN", "DEFAULT_SUPERVISOR_PERIOD",
           "PLACED_POLES_NEED_NO_REDESIGN", "SCENARIO_TERMS", "CAMPAIGN_BASE_KEY"]


#: First run index of an empirical threshold's fault-free calibration runs: far from any study's runs, so
#: that the calibration's random draws are independent of those of the runs the threshold then watches.
CALIBRATION_FIRST_RUN = 2 ** 62

#: The period (s) of the supervisors when no health monitor sets it (the collision supervisor alone).
DEFAULT_SUPERVISOR_PERIOD = 0.1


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
        """Read the old names of renamed keys (:data:`~wingwatch.scenario.tables.RENAMED_FAULT_KEYS`), with a
        warning."""
        if not isinstance(value, list):
            return value
        return [renamed_fault_keys(k, entry) for k, entry in enumerate(value)]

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
        return build_field("model", self.model.build)

    def build_topology(self) -> Topology:
        """The graph, with errors naming the ``topology`` section; its unused settings warned of."""
        _warn_of_unused("topology", self.topology.unused_settings())
        leader_required = FORMATION_NEEDS_THE_LEADER if self.control.source == "flight" else None
        return build_field("topology", lambda: self.topology.build(leader_required))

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
            return build_field("estimator", lambda: EstimatorGains(est.K1, est.K2, est.K3, est.K4, **weights)), {}
        from wingwatch import design  # deferred: cvxpy is only needed when designing

        if est.gains == "poles":
            return build_field("estimator", lambda: design.place_estimator_poles(
                model, [read_pole(pole) for pole in est.poles], rho1=weights["rho1"], mu=weights["mu"])), {}
        if est.gains == "file":
            path = self.design_file_path()
            gains = build_field("estimator.file", lambda: design.load_design_file(path, for_laplacian=True))
            self._warn_of_weights_off_their_gains(gains.weights)
            return gains, {"design_file": str(path)}
        known = [option.name for option in dataclasses.fields(design.DesignOptions)]
        unknown = [name for name in est.design if name not in known]
        if unknown:
            raise field_error(f"estimator.design: unknown option(s) {', '.join(unknown)}; known: {', '.join(known)}")
        # only the weights given: DesignOptions' defaults are Table 2's, and a mu not given is told apart (its
        # MuScaleWarning)
        options = build_field("estimator.design", lambda: design.DesignOptions(**{**est.given_weights, **est.design}))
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
        return build_field("flight", lambda: config.build(n_agents))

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

        :class:`~wingwatch.timing.AliasedSignalWarning`: a sinusoidal fault's
        ``angular_frequency`` at or above the Nyquist rate pi / dt, and the
        wind's ``gust_frequency_hz`` at or above 1 / (2 dt).
        :class:`~wingwatch.timing.SamplePeriodWarning`: a held random factor's ``sample_period``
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
        estimator = build_field("estimator", lambda: IntermediateEstimator(model, gains))
        schedule: dict[int, list] = {}
        names: dict[int, list[str]] = {}  # each signal's key, for the warnings that name it
        for k, entry in enumerate(self.faults):
            if entry.enabled:
                agent = self.agent_index(entry.agent, f"faults[{k}]", topology)
                schedule.setdefault(agent, []).append((entry.channel, build_field(f"faults[{k}]", entry.signal)))
                names.setdefault(agent, []).append(f"faults[{k}]")
        faults = build_field("faults", lambda: FaultSchedule(topology.n_agents, model.n_faults, schedule, names))
        failures: dict[int, list[ActuatorFailure]] = {}
        for k, entry in enumerate(self.actuator_failures):
            if entry.enabled:
                agent = self.agent_index(entry.agent, f"actuator_failures[{k}]", topology)
                for setting in entry.unused_settings():
                    warnings.warn(f"actuator_failures[{k}]: {setting}", UnusedSettingWarning,
                                  stacklevel=caller_stacklevel())
                failures.setdefault(agent, []).append(build_field(f"actuator_failures[{k}]", lambda e=entry: (
                    ActuatorFailure(e.kind, e.onset, *e.read_settings(), e.channel))))
        damage_cfg, wind_cfg = self.disturbances.damage, self.disturbances.wind
        damage = None if damage_cfg is None or not damage_cfg.enabled else build_field(
            "disturbances.damage", lambda: ComponentDamage(**damage_cfg.model_dump(exclude={"enabled"})))
        wind = None if wind_cfg is None or not wind_cfg.enabled else build_field(
            "disturbances.wind", lambda: WindModel(**wind_cfg.model_dump(exclude={"enabled"})))
        disturbances = build_field("disturbances", lambda: DisturbanceModel(model.n_disturbances, damage, wind))
        control = self.build_control(topology.n_agents)
        self.check_record(control)
        options = info.pop("design_options", None)
        certificate = info.pop("design_result", None)
        if "design_file" in info:  # its stored region certifies the file's gains on graphs of any size
            from wingwatch.design import load_design_certificate

            certificate = build_field("estimator.file", lambda: load_design_certificate(info["design_file"], estimator))
        attrs = {"scenario_name": self.name, "scenario": self.stored_text(),
                 "description": self.description, **info}
        communication = {k: build_field(f"communication_failures[{k}]", lambda e=entry, k=k: CommunicationFailure(
            self.agent_index(e.agent, f"communication_failures[{k}]", topology), e.kind, e.start,
            math.inf if e.end is None else e.end, e.leave))
            for k, entry in enumerate(self.communication_failures) if entry.enabled}
        warn_of_planned_graph_changes(communication, topology, self.reconfiguration.rewire, SCENARIO_TERMS)
        guard = build_field("reconfiguration", lambda: self.build_gain_guard(estimator, topology, info, options,
                                                                         certificate))
        if supervisors is None:
            supervisors = self.build_supervisors(estimator, topology, disturbances)
        if supervisor_period is None:
            supervisor_period = self.supervisor_period or DEFAULT_SUPERVISOR_PERIOD
        sim = self.simulation
        simulation = build_field("simulation", lambda: Simulation(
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
            threshold = build_field("health", lambda: self.build_threshold(estimator, topology, disturbances))
            compensable = self._compensable_agents(topology) if self.health.accommodate else None
            # no period of its own: it evaluates at the simulation's supervisor_period (health.period), whatever a
            # copy of the simulation (dataclasses.replace) is given
            monitor = build_field("health", lambda: HealthMonitor(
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
        """The scenario as TOML text that :func:`~wingwatch.scenario.files.load_scenario` reads back to this
        scenario (stored in the results when it differs from its file's text, or has none).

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


def _validated(where: str, model_type, data):
    try:
        return model_type.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(exc, model_type, prefix=where,
                                               top_level_keys=_top_level_keys())) from None


def _top_level_keys() -> set[str]:
    """The keys a scenario file gives at its top level (``name``, ``seed``, ``initial_state``, the tables)."""
    return {name for name, field in Scenario.model_fields.items() if not field.exclude}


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
        raise ScenarioError(format_validation_error(exc, Scenario, top_level_keys=_top_level_keys())) from None
    if scenario.flight is not None:  # checked whatever the control source, so that a misspelt key is never ignored
        from wingwatch.flight.config import FlightConfig

        _validated("flight", FlightConfig, scenario.flight)
    return scenario.model_copy(update={"source_text": source_text, "source_dir": source_dir})
