"""Fault and disturbance signals (paper Section 2.2.2 and Tables 1-2).

Two kinds of signal enter the per-agent model of eq. 3:

- additive faults f_i(t) through F (Table 1, "AF" column): :class:`Step`,
  :class:`Exponential`, :class:`Sinusoid`, :class:`Ramp`, collected per agent by
  :class:`FaultSchedule`; they are deterministic;
- disturbances d_i(t) through E: component damage (eq. 31,
  :class:`ComponentDamage`) and wind (eqs. 23-26, :class:`WindModel`),
  summed by :class:`DisturbanceModel` (eq. 27); they are random.

A wind model of one's own plugs in as a subclass of :class:`WindField` (the
template: the wind speed of every run and UAV over time); :class:`SteadyWind`
is the simplest one (a constant speed, 0 for calm air).

Every random number is drawn from a numpy Generator seeded by
:func:`component_rng` from the run's seed, the run index and a fixed
component number, and the per-sample random factors ("rand" in eqs. 25 and
31) are *held* over a fixed sample period. A run is therefore reproducible bit
for bit from its seed, and its random content does not change when the
integration step changes.
"""

from __future__ import annotations

import hashlib
from abc import ABC, abstractmethod
import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Literal, Mapping, Sequence

import numba
import numpy as np

from wingwatch.errors import ConfigurationError
from wingwatch.formatting import numbered
from wingwatch.topology import agent_keyed
from wingwatch.values import checked_event_times, is_index, is_number

__all__ = [
    "Step", "Exponential", "Sinusoid", "Ramp", "ramp_limit_problem", "FaultSchedule", "HeldUniform",
    "ComponentDamage", "WindField", "WindModel", "SteadyWind", "DisturbanceModel", "component_rng", "component_id",
    "COMPONENT_IDS",
]

TimeOrigin = Literal["absolute", "onset"]

#: Fixed stream numbers so that adding a component never changes another's draws.
COMPONENT_IDS = {"damage": 1, "wind_parameters": 2, "wind_gust_factor": 3, "wind_gust_uniform": 4,
                 "flight": 5, "health": 6, "events": 7}


def component_rng(seed: int, run_index: int, component: str) -> np.random.Generator:
    """The Generator of one random component of one run.

    Built from ``SeedSequence(seed, spawn_key=(run_index, component_id))``,
    so a run's draws depend only on (seed, run index, component), never on
    how runs are batched or distributed over workers. ``component`` is one
    of :data:`COMPONENT_IDS`, or a name of one's own (a plug-in's, e.g.
    ``"dryden_gust"``), whose stream is numbered from the name itself
    (:func:`component_id`), apart from the built-in ones.

    Examples
    --------
    >>> a, b = component_rng(1, 0, "dryden_gust").random(), component_rng(1, 0, "dryden_gust").random()
    >>> a == b, a == component_rng(1, 0, "wind_parameters").random()
    (True, False)
    """
    if seed < 0:
        raise ConfigurationError(f"seed must be a non-negative integer, got {seed}")
    sequence = np.random.SeedSequence(int(seed), spawn_key=(int(run_index), component_id(component)))
    return np.random.Generator(np.random.PCG64(sequence))


def component_id(component: str) -> int:
    """The stream number of a random component: :data:`COMPONENT_IDS`'s for a built-in one, else one above
    2**32 derived from the name (BLAKE2b), the same on every machine and in every version."""
    if not (isinstance(component, str) and component):
        raise ConfigurationError(f"a random component is named by a non-empty string, got {component!r}")
    if component in COMPONENT_IDS:
        return COMPONENT_IDS[component]
    digest = hashlib.blake2b(component.encode("utf-8"), digest_size=8).digest()
    return 2 ** 32 + int.from_bytes(digest, "little")


def _check_time(name: str, value: float) -> float:
    """``value`` as a float, or a ConfigurationError naming ``name`` unless a finite number >= 0 (a string, a bool
    too)."""
    if not (is_number(value) and value >= 0):
        raise ConfigurationError(f"{name} must be a finite time >= 0 s, got {value!r}")
    return float(value)


#: What :func:`_check_fields` accepts: a description and a test.
_FIELD_RULES = {"finite": ("a finite number", is_number),
                "positive": ("a finite number > 0", lambda v: is_number(v) and v > 0),
                "non-negative": ("a finite number >= 0", lambda v: is_number(v) and v >= 0),
                "index": ("an integer >= 0", is_index),
                "count": ("an integer >= 1", lambda v: is_index(v) and v >= 1)}


def _check_fields(owner, rule: str, *names: str) -> None:
    """Refuse the fields ``names`` of ``owner`` that break ``rule`` (a :data:`_FIELD_RULES` key), naming them."""
    wanted, accept = _FIELD_RULES[rule]
    for name in names:
        value = getattr(owner, name)
        if not accept(value):
            raise ConfigurationError(f"{type(owner).__name__} {name} must be {wanted}, got {value!r}")


# ---------------------------------------------------------------------------
# deterministic fault signals
# ---------------------------------------------------------------------------
class FaultSignal(ABC):
    """A scalar fault f(t), zero before its onset.

    A fault of one's own is a subclass with an ``onset`` (s, finite, >= 0)
    and :meth:`shape`; :meth:`event_times` lists where it jumps, if
    anywhere but the onset (docs/failures.md, A fault signal of your own).
    The simulator needs f alone: the plant and the estimator are integrated
    with f held over each step, never its derivative.
    """

    onset: float

    @abstractmethod
    def shape(self, t: np.ndarray) -> np.ndarray:
        """The signal's formula at the times ``t`` (s, an array; t >= onset), one value per time."""

    def value(self, t: np.ndarray) -> np.ndarray:
        """f(t): zero for t < onset (eq. 18's step), the formula from the onset on."""
        t = np.asarray(t, dtype=float)
        return np.where(t >= self.onset, self.shape(t), 0.0)

    def event_times(self) -> list[float]:
        """Times (s) where f jumps or kinks, at which the simulator starts a step: the onset."""
        return [self.onset]


def _check_shifted(signal, kind: str) -> None:
    """Validate the onset and time origin of a signal written in shifted time t - t_ref."""
    object.__setattr__(signal, "onset", _check_time(f"{kind} onset", signal.onset))
    if signal.time_origin not in ("absolute", "onset"):
        raise ConfigurationError(f"time_origin must be 'absolute' or 'onset', got {signal.time_origin!r}")


def _reference_time(signal) -> float:
    """t_ref of a shifted signal: 0 for absolute time, the onset for time since the onset."""
    return signal.onset if signal.time_origin == "onset" else 0.0


@dataclass(frozen=True)
class Step(FaultSignal):
    """f(t) = amplitude for t >= onset (Table 1, follower 1: 2.0 from 10 s)."""

    amplitude: float
    onset: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "onset", _check_time("step onset", self.onset))
        _check_fields(self, "finite", "amplitude")

    def shape(self, t):
        return np.full_like(t, self.amplitude, dtype=float)


@dataclass(frozen=True)
class Exponential(FaultSignal):
    """f(t) = amplitude exp(-rate_constant (t - t_ref)) for t >= onset, ``rate_constant`` >= 0 1/s.

    A positive ``rate_constant`` is a decay, zero a constant fault. The
    scenario key of ``kind = "exponential"`` has the same name (not
    ``rate``, which reads as the rate of change df/dt).

    ``time_origin="absolute"`` (t_ref = 0) is the paper's printed form for
    follower 3, -2 exp(-0.2 t) from 20 s, which starts at only -0.037;
    ``"onset"`` (t_ref = onset) starts at the full amplitude.
    """

    amplitude: float
    rate_constant: float
    onset: float = 0.0
    time_origin: TimeOrigin = "absolute"

    def __post_init__(self) -> None:
        _check_shifted(self, "exponential")
        _check_fields(self, "finite", "amplitude", "rate_constant")
        if self.rate_constant < 0:
            raise ConfigurationError(f"Exponential rate_constant must be >= 0 1/s, got {self.rate_constant!r}: "
                                     "amplitude exp(-rate_constant (t - t_ref)) with a negative rate constant grows "
                                     "without bound (overflowing in a long run); a decaying fault has rate_constant "
                                     "> 0, a constant one rate_constant = 0")

    def shape(self, t):
        return self.amplitude * np.exp(-self.rate_constant * (t - _reference_time(self)))


@dataclass(frozen=True)
class Sinusoid(FaultSignal):
    """f(t) = amplitude cos(angular_frequency (t - t_ref) + phase) for t >= onset.

    ``amplitude`` in fault units, ``angular_frequency`` >= 0 rad/s (a negative one is the same cosine
    with the phase negated: give that instead), ``phase`` in rad, ``onset`` in s.
    ``time_origin="absolute"`` (t_ref = 0, the default) is the paper's printed form: its leader fault is
    0.5 cos t from 20 s, which starts at 0.5 cos 20 = 0.204; ``"onset"`` (t_ref = onset) starts at
    amplitude cos(phase), the full amplitude with phase 0.

    Examples
    --------
    >>> [round(float(Sinusoid(0.5, 1.0, onset=20.0, time_origin=origin).value(np.array([20.0]))[0]), 3)
    ...  for origin in ("absolute", "onset")]
    [0.204, 0.5]
    """

    amplitude: float
    angular_frequency: float
    phase: float = 0.0
    onset: float = 0.0
    time_origin: TimeOrigin = "absolute"

    def __post_init__(self) -> None:
        _check_shifted(self, "sinusoid")
        _check_fields(self, "finite", "amplitude", "angular_frequency", "phase")
        _check_fields(self, "non-negative", "angular_frequency")

    def _arg(self, t):
        return self.angular_frequency * (t - _reference_time(self)) + self.phase

    def shape(self, t):
        return self.amplitude * np.cos(self._arg(t))


def ramp_limit_problem(slope: float, limit: float | None) -> str | None:
    """What is wrong with a ramp's saturation ``limit`` for its ``slope``, or None when it is usable.

    The ramp rises (or falls) from 0 towards the limit, so a limit needs
    the slope's sign, and a non-zero slope to reach it; 0 would be no fault.
    """
    if limit is None or (slope != 0 and limit != 0 and np.sign(limit) == np.sign(slope)):
        return None
    if slope == 0:
        return f"{limit:g} is never reached by a ramp of slope 0: remove limit or give a non-zero slope"
    return (f"must be non-zero and of the sign of slope = {slope:g} (the level the ramp rises or falls to from 0), "
            f"got {limit:g}")


@dataclass(frozen=True)
class Ramp(FaultSignal):
    """f(t) = slope (t - onset) for t >= onset, held at ``limit`` once it gets there (if given).

    ``slope`` in fault units per second; ``limit`` (fault units, the sign of
    the slope) saturates the ramp from onset + limit / slope on. A ramp
    fault of slope s is the case of docs/design.md's "steady lag of at most
    gamma s": its df/dt = s is constant, a DC input of the error system.

    Examples
    --------
    >>> Ramp(0.5, onset=2.0, limit=1.0).value(np.array([1.0, 2.0, 3.0, 4.0, 6.0]))
    array([0. , 0. , 0.5, 1. , 1. ])
    """

    slope: float
    onset: float = 0.0
    limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "onset", _check_time("ramp onset", self.onset))
        _check_fields(self, "finite", "slope")
        if self.limit is not None:
            _check_fields(self, "finite", "limit")
            problem = ramp_limit_problem(self.slope, self.limit)
            if problem:
                raise ConfigurationError(f"Ramp limit {problem}")

    @property
    def saturation_time(self) -> float:
        """The time (s) the ramp reaches its limit, inf without one."""
        return np.inf if self.limit is None else self.onset + self.limit / self.slope

    def shape(self, t):
        return self.slope * (np.minimum(t, self.saturation_time) - self.onset)

    def event_times(self) -> list[float]:
        """The onset, and the kink where the ramp reaches its limit."""
        return [self.onset] + ([self.saturation_time] if self.limit is not None else [])


@dataclass
class FaultSchedule:
    """Additive faults per agent and fault channel.

    ``faults[agent]`` is a list of (channel, FaultSignal), the channel an
    integer; signals on one channel add up. ``agent`` is the agent's index
    0..N-1 or its label (a string): the schedule knows no labels, so one
    naming agents by label is read against a graph before it gives values,
    by the :class:`~wingwatch.simulate.Simulation` it is given to (against its
    topology) or by :meth:`resolved`.
    ``names[agent]``, optional, says how the user gave each of its signals, in
    the same order (a scenario's ``faults[2]``), for the warnings that name a
    fault (:meth:`signal_names`).

    Examples
    --------
    >>> from wingwatch.topology import Topology
    >>> faults = FaultSchedule(4, 1, {"F2": [(0, Step(1.0, onset=2.0))]})
    >>> faults.resolved(Topology.paper_fig4().labels).onsets().tolist()
    [inf, inf, 2.0, inf]
    """

    n_agents: int
    n_faults: int
    faults: dict[int | str, list[tuple[int, FaultSignal]]] = field(default_factory=dict)
    names: dict[int | str, list[str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_fields(self, "count", "n_agents")
        _check_fields(self, "index", "n_faults")
        for name, what in (("faults", "a list of (channel, signal) pairs"), ("names", "a list of names")):
            if not isinstance(getattr(self, name), Mapping):
                raise ConfigurationError(f"FaultSchedule {name} must be a dict of agent -> {what} ({{}} for none), "
                                         f"got {type(getattr(self, name)).__name__} {getattr(self, name)!r:.80}")
        for agent, items in self.faults.items():
            if not (is_index(agent, self.n_agents) or isinstance(agent, str)):
                raise ConfigurationError(f"fault assigned to agent {agent!r}; the formation has "
                                         f"{numbered(self.n_agents, 'agent')} (an agent is its index or its label, a "
                                         "string)")
            if not isinstance(items, (list, tuple)):
                raise ConfigurationError(f"FaultSchedule faults[{agent}] must be a list of (channel, signal) pairs, "
                                         f"got {type(items).__name__} {items!r}")
            for k, item in enumerate(items):
                where = f"FaultSchedule faults[{agent}][{k}]"
                if not (isinstance(item, (tuple, list)) and len(item) == 2):
                    raise ConfigurationError(f"{where} must be a (channel, signal) pair, got {type(item).__name__} "
                                             f"{item!r}")
                channel, signal = item
                if not is_index(channel, self.n_faults):
                    raise ConfigurationError(f"{where}: fault on channel {channel!r}; the model has "
                                             f"{numbered(self.n_faults, 'fault channel')} (a channel is an integer "
                                             "index)")
                if not isinstance(signal, FaultSignal):
                    raise ConfigurationError(f"{where}: the signal must be a FaultSignal (Step, Exponential, "
                                             "Sinusoid, Ramp, or from Python a subclass of your own), got "
                                             f"{type(signal).__name__} {signal!r}")
                onset = getattr(signal, "onset", None)
                if not (is_number(onset) and onset >= 0):
                    raise ConfigurationError(f"{where} ({type(signal).__name__}): its onset must be a finite time "
                                             f">= 0 s, got {onset!r}")
        for agent, names in self.names.items():
            if not (isinstance(names, (list, tuple)) and all(isinstance(name, str) for name in names)
                    and len(names) == len(self.faults.get(agent, ()))):
                raise ConfigurationError(f"FaultSchedule names[{agent!r}] must be a list of one name per signal of "
                                         f"faults[{agent!r}] ({len(self.faults.get(agent, ()))}), got {names!r}")

    def resolved(self, labels: Sequence[str]) -> "FaultSchedule":
        """This schedule with its agents given by index, each label read in ``labels`` (the formation's, in the
        order of its indices); itself when it names none by label.

        Raises
        ------
        ConfigurationError
            Naming every key that is no label of ``labels`` and no index
            (:func:`~wingwatch.topology.agent_indices`' message).
        """
        if not self._labelled_agents():
            return self
        names = {agent: self.signal_names(agent) for agent in self.faults} if self.names else {}
        return dataclasses.replace(self, faults=agent_keyed(self.faults, labels, "faults", ConfigurationError),
                                   names=agent_keyed(names, labels, "faults", ConfigurationError))

    def _labelled_agents(self) -> list[str]:
        """The agents this schedule names by label (those :meth:`resolved` reads), in its order."""
        return [agent for agent in self.faults if isinstance(agent, str)]

    def _require_indices(self) -> None:
        """Refuse (ConfigurationError) to place faults on agents named by label: the schedule has no graph to read them
        in."""
        if labelled := self._labelled_agents():
            raise ConfigurationError(f"FaultSchedule names agents by label ({', '.join(map(repr, labelled))}) and has "
                                     "no formation to find them in: give it to a Simulation, which reads them against "
                                     "its topology, or use FaultSchedule.resolved(topology.labels)")

    def signal_names(self, agent: int) -> list[str]:
        """How each signal of ``faults[agent]`` is named in a message: its ``names`` entry, else its repr (with its
        channel when the model has several)."""
        if agent in self.names:
            return list(self.names[agent])
        return [f"{signal!r}" + (f" on fault channel {channel}" if self.n_faults > 1 else "")
                for channel, signal in self.faults.get(agent, ())]

    def values(self, times: np.ndarray) -> np.ndarray:
        """f at ``times`` (s), the signals of each agent and channel summed: shape (K, N, q)."""
        self._require_indices()
        out = np.zeros((times.size, self.n_agents, self.n_faults))
        for agent, items in self.faults.items():
            for k, (channel, signal) in enumerate(items):
                try:
                    values = signal.value(times)
                except ValueError as exc:  # numpy's broadcast of a shape() of the wrong shape against the onset mask
                    raise ConfigurationError(f"FaultSchedule faults[{agent}][{k}] ({type(signal).__name__}): its value "
                                             f"at {times.size} times failed ({exc}); shape() must give one value per "
                                             "time") from None
                if np.shape(values) != times.shape:
                    raise ConfigurationError(f"FaultSchedule faults[{agent}][{k}] ({type(signal).__name__}): its value "
                                             f"at {times.size} times has shape {np.shape(values)}, not {times.shape}")
                out[:, agent, channel] += values
        return out

    def onsets(self) -> np.ndarray:
        """Earliest fault onset per agent (s), inf where an agent has no fault."""
        return self.channel_onsets().min(axis=1, initial=np.inf)

    def channel_onsets(self) -> np.ndarray:
        """(N, q) earliest fault onset per agent and fault channel (s), inf where a channel has no fault."""
        self._require_indices()
        out = np.full((self.n_agents, self.n_faults), np.inf)
        for agent, items in self.faults.items():
            for channel, signal in items:
                out[agent, channel] = min(out[agent, channel], signal.onset)
        return out

    def event_times(self) -> list[float]:
        """The signals' :meth:`~FaultSignal.event_times` (onsets, a ramp's saturation), where the simulator aligns a
        step boundary."""
        return sorted({t for agent, items in self.faults.items() for k, (_, signal) in enumerate(items)
                       for t in checked_event_times(signal, f"FaultSchedule faults[{agent}][{k}]: ")})


# ---------------------------------------------------------------------------
# random disturbances
# ---------------------------------------------------------------------------
class HeldUniform:
    """Uniform random numbers on [low, high] held over a fixed sample period.

    Sample k covers [k T, (k + 1) T). Each run has its own Generator, used by
    this signal alone, and draws ``width`` numbers per sample in sample order,
    so the values do not depend on how the time axis is cut into blocks.
    """

    #: Samples drawn ahead per refill (one Generator call per run per refill): at least
    #: MIN_DRAW_AHEAD, more while a refill holds at most DRAW_BUDGET numbers (samples x runs
    #: x width), never more than MAX_DRAW_AHEAD, which bounds the numbers drawn past the end of a run.
    MIN_DRAW_AHEAD, MAX_DRAW_AHEAD = 256, 1024
    DRAW_BUDGET = 2_000_000

    def __init__(self, rngs: list[np.random.Generator], width: int, low: float, high: float,
                 period: float) -> None:
        if not period > 0:
            raise ConfigurationError(f"random sample period must be > 0 s, got {period}")
        self.rngs, self.width, self.low, self.high, self.period = rngs, width, low, high, period
        self._base = 0  # sample index of self._held[0]
        self._held = np.zeros((0, len(rngs), width))

    def window(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The held samples covering ``times`` (non-decreasing, continuing the last call).

        Returns ``(held, rows)``: C-contiguous samples of shape (S, R, width)
        and per time the sample (row of ``held``) in force then, so that the
        values are ``held[rows]`` without materialising them.
        """
        index = np.floor(np.asarray(times) / self.period + 1e-9).astype(np.int64)
        if index[0] < self._base:
            raise ConfigurationError("held random signal evaluated backwards in time")
        kept = self._held[index[0] - self._base:]
        missing = index[-1] + 1 - (self._base + self._held.shape[0])
        if missing > 0:
            # draw ahead, so that each run's Generator is called once per refill
            # rather than once per block (the stream, hence the values, is the same)
            ahead = min(self.MAX_DRAW_AHEAD,
                        max(self.MIN_DRAW_AHEAD, self.DRAW_BUDGET // max(1, len(self.rngs) * self.width)))
            fresh = np.empty((len(self.rngs), max(missing, ahead), self.width))
            for run, rng in enumerate(self.rngs):
                # the same numbers, in the same order, as rng.uniform(low, high, (count, width))
                rng.random(out=fresh[run])
            fresh *= self.high - self.low
            fresh += self.low
            held = np.empty((kept.shape[0] + fresh.shape[1],) + kept.shape[1:])  # C order, unlike concatenate
            held[:kept.shape[0]] = kept
            held[kept.shape[0]:] = fresh.transpose(1, 0, 2)
            kept = held
        self._held, self._base = kept, int(index[0])
        return self._held, index - self._base

    def values(self, times: np.ndarray) -> np.ndarray:
        """Held samples at ``times`` (non-decreasing, continuing the last call): (K, R, width)."""
        held, rows = self.window(times)
        return held[rows]


# The compiled loops below run over flattened (runs x width) rows with a plain
# loop index, which numba compiles to contiguous, vectorised loads and stores.

@numba.njit(cache=True, nogil=True)
def _scaled_rows(held, rows, scale, out):
    """out[k] = scale[k] * held[rows[k]] over flattened (runs x width) rows."""
    for k in range(rows.shape[0]):
        sample, target, factor = held[rows[k]], out[k], scale[k]
        for lane in range(target.shape[0]):
            target[lane] = factor * sample[lane]


def _flat_rows(values: np.ndarray) -> np.ndarray:
    """(S, R, width) C-contiguous as a (S, R * width) view."""
    return values.reshape(values.shape[0], -1)


@numba.njit(cache=True, nogil=True)
def _accumulate(d, channel, term, assign):
    """d[k, r, i, channel] (+)= term[k, r, i], or term[k, r, 0] broadcast over the UAVs i.

    ``assign``: write instead of add (the channel's first term, so ``d``
    needs no zero fill).
    """
    shared = term.shape[2] == 1
    first, channel = np.uint64(0), np.uint64(channel)
    for k in range(np.uint64(d.shape[0])):
        for r in range(np.uint64(d.shape[1])):
            for i in range(np.uint64(d.shape[2])):
                value = term[k, r, first] if shared else term[k, r, i]
                d[k, r, i, channel] = value if assign else d[k, r, i, channel] + value


@numba.njit(cache=True, nogil=True)
def _wind_rows(constant, static_max, dynamic_max, profile, phase, factor, uniform, rows, additive, out):
    """Eq. 26 per time k and flattened (runs x width) lane: V_const + V_smax profile + gust."""
    for k in range(rows.shape[0]):
        f, u, target = factor[rows[k]], uniform[rows[k]], out[k]
        ramp, sine = profile[k], np.sin(phase[k])
        for lane in range(target.shape[0]):
            static = constant[lane] + static_max[lane] * ramp
            if additive:
                target[lane] = static + (dynamic_max[lane] * f[lane] * sine + u[lane])
            else:
                target[lane] = static + dynamic_max[lane] * f[lane] * np.sin(phase[k] + u[lane])


@dataclass(frozen=True)
class ComponentDamage:
    """Component damage as a disturbance (eq. 31): d_D(t) = scale e^(-3/t) rand[low, high].

    ``e^(-3/t)`` is taken as its limit 0 at t = 0. Eq. 31 gives every UAV
    the same model without saying whether the draws are the same too;
    ``shared=False`` (default) gives each UAV its own draws, since damage is a
    property of each airframe (docs/math.md). ``scale``, ``low`` <= ``high``
    are finite, ``time_constant`` >= 0 (0: no envelope), ``sample_period`` > 0.
    """

    scale: float = 0.5
    time_constant: float = 3.0
    low: float = -2.0
    high: float = 2.0
    sample_period: float = 0.1
    shared: bool = False
    channel: int = 0

    def __post_init__(self) -> None:
        _check_fields(self, "finite", "scale", "low", "high")
        _check_fields(self, "non-negative", "time_constant")
        _check_fields(self, "positive", "sample_period")
        _check_fields(self, "index", "channel")
        if self.low > self.high:
            raise ConfigurationError(f"ComponentDamage needs low <= high, got low={self.low}, high={self.high}")


#: What :meth:`WindField.draw` returns: the wind speed (m/s) at consecutive blocks of times, (K, R, N) or (K, R, 1).
WindSpeed = Callable[[np.ndarray], np.ndarray]


class WindField(ABC):
    """Template of a wind model: the wind speed d_w (m/s) of every run and UAV, blowing toward ``direction_deg``.

    The wind enters the model of eq. 3 as the disturbance channel
    ``channel`` of d (eq. 27), and the formation flight (docs/flight.md) as
    a ground velocity of that speed toward ``direction_deg`` (degrees from
    the x axis). A subclass sets both attributes and implements
    :meth:`draw`; :meth:`event_times` and :meth:`bound` have defaults.
    :class:`DisturbanceModel` takes any subclass, and the simulator needs
    nothing else, so a new wind plugs in without touching it.
    """

    channel: int = 0
    direction_deg: float = 0.0
    #: Whether every UAV of a run flies in the same wind; a model that draws each UAV's own sets it False, and
    #: the formation's flight checks then bound each UAV's wind on its own (docs/flight.md, section 3).
    shared: bool = True

    @abstractmethod
    def draw(self, seed: int, run_indices: np.ndarray, n_agents: int) -> WindSpeed:
        """Draw each run's random wind; return its speed as a function of time.

        Parameters
        ----------
        seed : int
            The simulation's base seed.
        run_indices : ndarray of int
            The runs of the batch: run r draws from
            ``component_rng(seed, r, component)`` with components of its own,
            so that a run is the same whatever batch it is simulated in.
        n_agents : int
            UAVs of the formation.

        Returns
        -------
        callable
            ``speed(times)`` for consecutive blocks of times (s, one array per
            block, non-decreasing from one call to the next): the speed in m/s
            of shape (K, R, N), or (K, R, 1) when every UAV flies in the same wind.
        """

    def event_times(self) -> list[float]:
        """Times (s) where the wind changes abruptly, at which the simulator starts a step (default: none)."""
        return []

    def steady_speed(self, start: float, end: float) -> float | None:
        """An upper bound on the steady part of the speed (m/s) from ``start`` to ``end`` (s), over any run: the
        wind a formation's path is checked against (docs/flight.md, section 3), gusts left out (an airspeed loop
        cannot follow them, and they average out over a turn).

        The default, None, says nothing: the path is then checked in still air, with a warning
        (:class:`~wingwatch.flight.source.StillAirCheckWarning`).
        """
        return None

    def bound(self, method: Literal["rms", "peak"]) -> float:
        """An upper bound on the RMS (``rms``) or the peak (``peak``) of the speed over any run, in m/s.

        The health monitor's detection threshold scales it (docs/failures.md);
        the default says that this wind gives none, so such a threshold is refused.
        """
        raise NotImplementedError(f"{type(self).__name__} gives no {method} bound on its wind speed: define "
                                  f"{type(self).__name__}.bound(method), give the bound yourself "
                                  "(DetectionThreshold.from_error_system's disturbance_bound), or calibrate the "
                                  "threshold on fault-free runs (DetectionThreshold.empirical)")


@dataclass(frozen=True)
class SteadyWind(WindField):
    """A wind of constant speed (m/s) toward ``direction_deg``, the same for every run and UAV; 0 is calm air.

    Examples
    --------
    >>> speed = SteadyWind(3.0).draw(seed=0, run_indices=np.array([0, 1]), n_agents=4)
    >>> speed(np.array([0.0, 0.01, 0.02])).shape
    (3, 2, 1)
    """

    speed: float = 0.0
    direction_deg: float = 0.0
    channel: int = 0

    def __post_init__(self) -> None:
        _check_fields(self, "finite", "speed", "direction_deg")
        _check_fields(self, "index", "channel")

    def draw(self, seed: int, run_indices: np.ndarray, n_agents: int) -> WindSpeed:
        return lambda times: np.full((np.size(times), len(run_indices), 1), float(self.speed))

    def steady_speed(self, start: float, end: float) -> float:
        """The wind's speed: it is all steady."""
        return abs(float(self.speed))

    def bound(self, method: Literal["rms", "peak"]) -> float:
        return abs(float(self.speed))


@dataclass(frozen=True)
class WindModel(WindField):
    """Static ramp plus dynamic gust wind speed (eqs. 23-26), in m/s.

    V_s(t) = V_const + V_a(t) (eq. 23) with the ramp V_a of eq. 24:
    0 up to t0, up linearly to V_smax at t1, down to 0 at t2, 0 after.
    ``ramp_form="continuous"`` (default) uses V_smax (t - t2)/(t1 - t2) on
    (t1, t2]; ``"literal"`` uses the printed V_smax (t - t1)/(t1 - t2), which
    jumps to 0 at t1 and ends at -V_smax (docs/math.md).

    V_d(t) = V_dmax rand(-1, 1) sin(2 pi t) + U(-pi, pi) (eq. 25):
    ``gust_form="additive"`` (default, as printed) adds the uniform number to
    the speed; ``"phase"`` reads it as a random phase,
    V_dmax rand(-1, 1) sin(2 pi t + U(-pi, pi)). Both random factors are held
    over ``sample_period``.

    V_const, V_smax and V_dmax are drawn once per run from the ranges of
    Table 2. Eq. 32 gives every UAV the same model without saying whether
    the draws are the same too; ``shared=True`` (default: the formation
    flies through one wind field, docs/math.md) gives every UAV the same
    wind, ``False`` draws each UAV's parameters and samples independently.
    """

    constant_range: tuple[float, float] = (-2.0, 2.0)
    static_max_range: tuple[float, float] = (-5.0, 5.0)
    dynamic_max_range: tuple[float, float] = (-15.0, 15.0)
    t0: float = 5.0
    t1: float = 30.0
    t2: float = 400.0
    gust_frequency_hz: float = 1.0
    sample_period: float = 0.1
    ramp_form: Literal["continuous", "literal"] = "continuous"
    gust_form: Literal["additive", "phase"] = "additive"
    shared: bool = True
    direction_deg: float = 0.0
    channel: int = 0

    def __post_init__(self) -> None:
        _check_fields(self, "non-negative", "t0", "t1", "t2")
        _check_fields(self, "positive", "gust_frequency_hz", "sample_period")
        _check_fields(self, "finite", "direction_deg")
        _check_fields(self, "index", "channel")
        if not 0 <= self.t0 < self.t1 < self.t2:
            raise ConfigurationError(f"wind times need 0 <= t0 < t1 < t2, got t0={self.t0}, t1={self.t1}, t2={self.t2}")
        for name in ("constant_range", "static_max_range", "dynamic_max_range"):
            value = getattr(self, name)
            if not (isinstance(value, (tuple, list)) and len(value) == 2 and all(map(is_number, value))
                    and value[0] <= value[1]):
                raise ConfigurationError(f"wind {name} must be finite [low, high] with low <= high, got {value!r}")
        if self.ramp_form not in ("continuous", "literal"):
            raise ConfigurationError(f"ramp_form must be 'continuous' or 'literal', got {self.ramp_form!r}")
        if self.gust_form not in ("additive", "phase"):
            raise ConfigurationError(f"gust_form must be 'additive' or 'phase', got {self.gust_form!r}")

    def ramp(self, t: np.ndarray, static_max: np.ndarray) -> np.ndarray:
        """V_a(t) of eq. 24 for per-lane maxima ``static_max`` (broadcast against t[:, None, None])."""
        return static_max * self.ramp_profile(t)[:, None, None]

    def ramp_profile(self, t: np.ndarray) -> np.ndarray:
        """V_a(t) / V_smax: the ramp's shape in time alone, the same for every run and UAV."""
        t = np.asarray(t, dtype=float)
        up = (t - self.t0) / (self.t1 - self.t0)
        end = self.t2 if self.ramp_form == "continuous" else self.t1
        down = (t - end) / (self.t1 - self.t2)
        return np.where(t <= self.t0, 0.0, np.where(t <= self.t1, up, np.where(t <= self.t2, down, 0.0)))

    def draw(self, seed: int, run_indices: np.ndarray, n_agents: int) -> WindSpeed:
        """Each run's V_const, V_smax, V_dmax (Table 2 ranges) and held gust factors; d_w(t) of eq. 26."""
        width = 1 if self.shared else n_agents
        rngs = [component_rng(seed, r, "wind_parameters") for r in run_indices]
        params = np.stack([np.stack([rng.uniform(*self.constant_range, size=width),
                                     rng.uniform(*self.static_max_range, size=width),
                                     rng.uniform(*self.dynamic_max_range, size=width)]) for rng in rngs])
        constant, static_max, dynamic_max = (np.ascontiguousarray(params[:, k]) for k in range(3))
        gust_factor = HeldUniform([component_rng(seed, r, "wind_gust_factor") for r in run_indices],
                                  width, -1.0, 1.0, self.sample_period)
        gust_uniform = HeldUniform([component_rng(seed, r, "wind_gust_uniform") for r in run_indices],
                                   width, -np.pi, np.pi, self.sample_period)

        def speed(times: np.ndarray) -> np.ndarray:
            factor, rows = gust_factor.window(times)
            uniform, _ = gust_uniform.window(times)
            out = np.empty((times.size,) + constant.shape)
            _wind_rows(constant.ravel(), static_max.ravel(), dynamic_max.ravel(), self.ramp_profile(times),
                       2.0 * np.pi * self.gust_frequency_hz * np.asarray(times, dtype=float),
                       _flat_rows(factor), _flat_rows(uniform), rows, self.gust_form == "additive", _flat_rows(out))
            return out
        return speed

    def steady_speed(self, start: float, end: float) -> float:
        """max|V_const| + max|V_smax| max|V_a / V_smax| from ``start`` to ``end`` (s): the constant wind and the
        ramp of eq. 24 (tens to hundreds of seconds long), without the gust of eq. 25 (``gust_frequency_hz``)."""
        v_const, v_static = (max(abs(v) for v in values) for values in (self.constant_range, self.static_max_range))
        # the ramp is piecewise linear: its largest size on [start, end] is at an end or a break point inside
        times = [start, end, *(t for t in (self.t0, self.t1, self.t2) if start < t < end)]
        return float(v_const + v_static * np.abs(self.ramp_profile(np.array(times))).max())

    def event_times(self) -> list[float]:
        """The ramp's break points t0, t1, t2 (eq. 24)."""
        return [self.t0, self.t1, self.t2]

    def bound(self, method: Literal["rms", "peak"]) -> float:
        """A bound on the wind speed d_w of eq. 26 (m/s): its peak (``"peak"``) or RMS (``"rms"``).

        For either method the static wind |V_s| <= max|V_const| + max|V_smax| (eqs. 23-24: the ramp's profile is at
        most 1 in size); the gust's bound (:meth:`_gust_bound`) adds to it (triangle inequality).
        """
        v_const, v_static = (max(abs(v) for v in values) for values in (self.constant_range, self.static_max_range))
        return float(v_const + v_static + self._gust_bound(method))

    def _gust_bound(self, method: Literal["rms", "peak"]) -> float:
        """A bound on the gust V_d of eq. 25 (m/s), by ``gust_form``.

        Its sine term V_dmax rand(-1, 1) sin(2 pi t + phase) has peak max|V_dmax| and RMS at most
        max|V_dmax| / sqrt(6): rand(-1, 1) has RMS 1 / sqrt(3) and the sine 1 / sqrt(2), over a period in the
        additive form and at every t over the uniform phase in the phase form. In the additive form U(-pi, pi)
        adds to the speed: pi to the peak, its RMS pi / sqrt(3) to the RMS. In the phase form it is the sine's
        phase (rad), not a speed, and adds nothing.
        """
        v_dynamic = max(abs(v) for v in self.dynamic_max_range)
        sine = v_dynamic if method == "peak" else v_dynamic / np.sqrt(6.0)
        if self.gust_form == "phase":
            return float(sine)
        return float(sine + (np.pi if method == "peak" else np.pi / np.sqrt(3.0)))


class DisturbanceModel:
    """The total disturbance d_i = d_Di + d_wi (eq. 27) of every run and agent.

    Call :meth:`reset` once per batch, then :meth:`values` on consecutive
    blocks of times.
    """

    def __init__(self, n_disturbances: int, damage: ComponentDamage | None = None,
                 wind: WindField | None = None) -> None:
        self.n_disturbances = n_disturbances
        self.damage, self.wind = damage, wind
        _check_fields(self, "index", "n_disturbances")
        if damage is not None and not isinstance(damage, ComponentDamage):
            raise ConfigurationError(f"damage must be a ComponentDamage or None, got {type(damage).__name__} "
                                     f"{damage!r:.80}")
        if wind is not None and not isinstance(wind, WindField):
            raise ConfigurationError(f"wind must be a WindField (WindModel, SteadyWind or a subclass of your own), got "
                                     f"{type(wind).__name__}")
        if wind is not None and not is_number(wind.direction_deg):
            raise ConfigurationError(f"{type(wind).__name__}.direction_deg must be a finite number of degrees, got "
                                     f"{wind.direction_deg!r}")
        for part in (damage, wind):
            if part is not None and not is_index(part.channel, n_disturbances):
                raise ConfigurationError(f"{type(part).__name__} acts on disturbance channel {part.channel!r}; the "
                                         f"model has {numbered(n_disturbances, 'disturbance channel')} (a channel is "
                                         "an integer index)")

    def __repr__(self) -> str:
        return f"DisturbanceModel({self.n_disturbances}, damage={self.damage!r}, wind={self.wind!r})"

    def reset(self, seed: int, run_indices: np.ndarray, n_agents: int) -> None:
        """Draw each run's random parameters and start its held samples at t = 0."""
        self.n_runs, self.n_agents = len(run_indices), n_agents
        if self.damage is not None:
            width = 1 if self.damage.shared else n_agents
            rngs = [component_rng(seed, r, "damage") for r in run_indices]
            self._damage_noise = HeldUniform(rngs, width, self.damage.low, self.damage.high,
                                             self.damage.sample_period)
        if self.wind is not None:
            self._wind_speed = self.wind.draw(seed, np.asarray(run_indices), n_agents)
            if not callable(self._wind_speed):
                raise ConfigurationError(f"{type(self.wind).__name__}.draw must return the wind speed as a function of "
                                         f"time, speed(times); it returned a {type(self._wind_speed).__name__}")

    def wind_speed(self, times: np.ndarray) -> np.ndarray:
        """d_w(t) of the wind model (eq. 26 for :class:`WindModel`) in m/s: shape (K, R, N), or (K, R, 1) for a
        wind the same for every UAV."""
        name = type(self.wind).__name__
        speed = self._wind_speed(times)
        if not (isinstance(speed, np.ndarray) and speed.dtype == np.float64):
            given = np.asarray(speed)
            if not (np.issubdtype(given.dtype, np.floating) or np.issubdtype(given.dtype, np.integer)):
                raise ConfigurationError(f"{name}: the wind speed must be real numbers (m/s); got "
                                         f"{type(speed).__name__} of {given.dtype}")
            speed = given.astype(float)
        expected = [(times.size, self.n_runs, n) for n in (self.n_agents, 1)]
        if speed.shape not in expected:
            raise ConfigurationError(f"{name}: the wind speed of {times.size} times must have shape "
                                     f"{expected[0]} or {expected[1]} (times, runs, UAVs), got {speed.shape}")
        return speed

    def damage_value(self, times: np.ndarray) -> np.ndarray:
        """d_D(t) of eq. 31: shape (K, R, N), or (K, R, 1) for shared damage."""
        dm = self.damage
        times = np.asarray(times, dtype=float)
        with np.errstate(divide="ignore"):
            envelope = np.where(times > 0, np.exp(-dm.time_constant / np.where(times > 0, times, 1.0)), 0.0)
        held, rows = self._damage_noise.window(times)
        out = np.empty((times.size,) + held.shape[1:])
        _scaled_rows(_flat_rows(held), rows, dm.scale * envelope, _flat_rows(out))
        return out

    def values(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Disturbance d (K, R, N, r) and wind speed (K, R, N) or None without wind."""
        shape = (times.size, self.n_runs, self.n_agents)
        d = np.empty(shape + (self.n_disturbances,))
        written: set[int] = set()

        def add(channel: int, term: np.ndarray) -> None:
            _accumulate(d, channel, term, channel not in written)
            written.add(channel)

        wind = None
        if self.damage is not None:
            add(self.damage.channel, self.damage_value(times))
        if self.wind is not None:
            wind = self.wind_speed(times)
            add(self.wind.channel, wind)
            wind = np.broadcast_to(wind, shape)
        for channel in set(range(self.n_disturbances)) - written:
            d[..., channel] = 0.0
        return d, wind

    def event_times(self) -> list[float]:
        """Where the wind changes abruptly (the ramp's break points of eq. 24), where the simulator starts a step."""
        return [] if self.wind is None else checked_event_times(self.wind)

