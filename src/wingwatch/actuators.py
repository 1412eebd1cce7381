"""Actuator failures applied to the control input (paper eqs. 17-18).

From its onset time t_f an actuator's output ubar replaces the commanded
input u_in:

    u(t) = u_in(t) + sigma(t - t_f) (ubar(t) - u_in(t)),   sigma = unit step (eq. 18).

The failure types the paper names (Section 2.2.2 (1)) and one more:

- ``lock_in_place``: the actuator freezes at the command it had at t_f;
- ``hard_over``: it runs to a stop and stays there (``value``, signed, m/s^2,
  required);
- ``floating``: it floats free and delivers no control (``value``, default 0);
- ``loss_of_effectiveness``: it delivers ``effectiveness`` times the command.

A setting the kind does not read (``effectiveness`` with ``lock_in_place``,
``value`` with ``loss_of_effectiveness``, ...) is refused rather than
ignored (:data:`FAILURE_SETTINGS`).

The step function :func:`actuator_step` is compiled with numba so that the
flight kernel and the open-loop input path both call this one implementation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from wingwatch.errors import ConfigurationError, WingwatchWarning
from wingwatch.formatting import numbered
from wingwatch.values import is_index, is_number

__all__ = ["ActuatorFailure", "ActuatorBank", "actuator_step", "FAILURE_CODES", "FAILURE_SETTINGS",
           "COMMAND_IGNORING_KINDS", "check_failure_settings", "IdleActuatorFailureWarning"]

FailureKind = Literal["lock_in_place", "hard_over", "floating", "loss_of_effectiveness"]

#: Integer codes used inside compiled kernels.
FAILURE_CODES = {"none": 0, "lock_in_place": 1, "hard_over": 2, "floating": 3, "loss_of_effectiveness": 4}

#: The settings each kind reads, and what the kind does (said when a setting it does not read is given).
FAILURE_SETTINGS = {
    "lock_in_place": ((), "the actuator holds the command it had at the onset"),
    "hard_over": (("value",), "the actuator delivers its stop, value"),
    "floating": (("value",), "the actuator delivers value (default 0)"),
    "loss_of_effectiveness": (("effectiveness",), "the actuator delivers effectiveness times the command"),
}

class IdleActuatorFailureWarning(WingwatchWarning):
    """An actuator failure cannot act: under a command u = 0 throughout, its output is 0, as a healthy actuator's.

    See :meth:`ActuatorFailure.output_under_zero_command` and
    :meth:`wingwatch.simulate.Simulation.idle_actuator_failures`.
    """


#: Kinds whose output, from the onset on, does not depend on the command (no command change can act through them).
COMMAND_IGNORING_KINDS = ("lock_in_place", "hard_over", "floating")


def unused_failure_settings(kind: str, value: float | None, effectiveness: float | None) -> list[str]:
    """Each given setting that ``kind`` does not read, with what the kind does (``None``: not given)."""
    if kind not in FAILURE_SETTINGS:
        raise ConfigurationError(f"unknown actuator failure kind {kind!r}; use one of {', '.join(FAILURE_SETTINGS)}")
    used, meaning = FAILURE_SETTINGS[kind]
    return [f"{name} = {given!r} is not used by kind = {kind!r} ({meaning})"
            for name, given in (("value", value), ("effectiveness", effectiveness))
            if given is not None and name not in used]


def check_failure_settings(kind: str, value: float | None, effectiveness: float | None) -> None:
    """Refuse, naming the setting, a ``value`` or ``effectiveness`` that ``kind`` does not read, or a missing one.

    ``None`` means "not given". ``hard_over`` needs ``value`` (its stop) and
    ``loss_of_effectiveness`` needs ``effectiveness``: a default of 0 would
    silently make either a floating actuator.
    """
    unused = unused_failure_settings(kind, value, effectiveness)
    if unused:
        raise ConfigurationError(f"{unused[0]}; remove it")
    if kind == "hard_over" and value is None:
        raise ConfigurationError("kind = 'hard_over' needs value, the stop the actuator runs to (signed, m/s^2); "
                                 "for an actuator that delivers nothing use kind = 'floating'")
    if kind == "loss_of_effectiveness" and effectiveness is None:
        raise ConfigurationError("kind = 'loss_of_effectiveness' needs effectiveness, the fraction of the command "
                                 "delivered (0 <= effectiveness < 1); for an actuator that delivers nothing use "
                                 "kind = 'floating'")


@dataclass(frozen=True)
class ActuatorFailure:
    """One actuator failure of one agent.

    Parameters
    ----------
    kind : {"lock_in_place", "hard_over", "floating", "loss_of_effectiveness"}
    onset : float
        t_f in seconds.
    value : float, optional
        Stop position for ``hard_over`` (required) and the floating output
        for ``floating`` (default 0), in m/s^2; refused for the other kinds.
    effectiveness : float, optional
        Fraction of the command delivered under ``loss_of_effectiveness``,
        in [0, 1), required by ``loss_of_effectiveness``; refused for the other kinds.
    channel : int
        Which control input (0-based) fails.
    """

    kind: FailureKind
    onset: float
    value: float | None = None
    effectiveness: float | None = None
    channel: int = 0

    def __post_init__(self) -> None:
        check_failure_settings(self.kind, self.value, self.effectiveness)
        if not (is_number(self.onset) and self.onset >= 0):
            raise ConfigurationError(f"actuator failure onset must be a time >= 0 s, got {self.onset!r}")
        if self.value is not None and not is_number(self.value):
            raise ConfigurationError(f"actuator failure value must be a finite number, got {self.value!r}")
        if self.effectiveness is not None and not (is_number(self.effectiveness) and 0.0 <= self.effectiveness < 1.0):
            raise ConfigurationError(f"loss_of_effectiveness needs 0 <= effectiveness < 1, got {self.effectiveness!r}")
        if not is_index(self.channel):  # a bool would index every input as a mask, a float none
            raise ConfigurationError(f"actuator failure channel must be an integer >= 0 (the input that fails, "
                                     f"0-based), got {self.channel!r}")

    def output_under_zero_command(self) -> float:
        """The failed actuator's output (m/s^2) from the onset on when the command is u_in = 0 throughout.

        From eq. 18: ``lock_in_place`` holds the command at the onset, 0;
        ``loss_of_effectiveness`` delivers effectiveness x 0 = 0; ``hard_over``
        and ``floating`` deliver ``value`` (floating's default 0) whatever the
        command. An output of 0 is the healthy actuator's: such a failure
        cannot act under a zero command (:class:`IdleActuatorFailureWarning`).
        """
        if self.kind in ("hard_over", "floating"):
            return 0.0 if self.value is None else float(self.value)
        return 0.0


class ActuatorBank:
    """Failure parameters for every lane (run, agent, input channel), flattened.

    Holds the lock-in-place memory, so one bank belongs to one simulation.
    """

    def __init__(self, failures: dict[int, list[ActuatorFailure]], n_runs: int, n_agents: int,
                 n_inputs: int) -> None:
        shape = (n_runs, n_agents, n_inputs)
        self.shape = shape
        self.onset = np.full(shape, np.inf)
        self.kind = np.zeros(shape, dtype=np.int64)
        self.value = np.zeros(shape)
        self.effectiveness = np.ones(shape)
        for agent, items in failures.items():
            if isinstance(agent, str):
                raise ConfigurationError(f"actuator failure names agent {agent!r} by label, and an ActuatorBank has "
                                         "no formation to find it in: give the failures to a Simulation, which reads "
                                         "labels against its topology")
            if not is_index(agent, n_agents):
                raise ConfigurationError(f"actuator failure names agent {agent!r}; the formation has "
                                         f"{numbered(n_agents, 'agent')}")
            for channel, failure in _one_per_input(agent, items).items():
                if channel >= n_inputs:
                    raise ConfigurationError(f"actuator failure on input {channel}; the model has "
                                             f"{numbered(n_inputs, 'input')}")
                self.onset[:, agent, channel] = failure.onset
                self.kind[:, agent, channel] = FAILURE_CODES[failure.kind]
                self.value[:, agent, channel] = 0.0 if failure.value is None else failure.value
                self.effectiveness[:, agent, channel] = (
                    1.0 if failure.effectiveness is None else failure.effectiveness)  # read by its kind only
        self.held = np.zeros(shape)
        self.is_held = np.zeros(shape, dtype=np.bool_)

    @property
    def any(self) -> bool:
        """True when some lane has a failure scheduled."""
        return bool(self.kind.any())

    def flat(self) -> tuple[np.ndarray, ...]:
        """Flat views (onset, kind, value, effectiveness, held, is_held) for kernels."""
        return tuple(a.reshape(-1) for a in (self.onset, self.kind, self.value, self.effectiveness,
                                             self.held, self.is_held))

    def apply_block(self, times: np.ndarray, u_cmd: np.ndarray) -> np.ndarray:
        """Applied input for a block of commands ``u_cmd`` of shape (K, R, N, m) at ``times`` (K,)."""
        out = np.empty(u_cmd.shape)  # C order: each out[k].reshape(-1) is a view
        lanes = self.flat()
        for k in range(times.size):
            actuator_step(u_cmd[k].reshape(-1), times[k], *lanes, out[k].reshape(-1))
        return out


def _one_per_input(agent: int, failures: list[ActuatorFailure]) -> dict[int, ActuatorFailure]:
    """The failure of each input of ``agent``, in the order listed; a ConfigurationError naming them where an input has
    several: a lane holds one failure, so the later entry would replace the earlier one, which would never act
    although listed."""
    by_channel: dict[int, list[ActuatorFailure]] = {}
    for failure in failures:
        by_channel.setdefault(failure.channel, []).append(failure)
    for channel, same in by_channel.items():
        if len(same) > 1:
            listed = ", ".join(f"{f.kind} from {f.onset:g} s" for f in same)
            raise ConfigurationError(f"agent {agent} has {len(same)} actuator failures of input {channel} ({listed}): "
                                     "an input fails once in a run; keep one of them")
    return {channel: failure for channel, (failure,) in by_channel.items()}


@numba.njit(cache=True, nogil=True)
def actuator_step(u_cmd, t, onset, kind, value, effectiveness, held, is_held, out):
    """Write into ``out`` the applied input of every lane at time ``t`` for commands ``u_cmd`` (1-D, one per lane)."""
    for k in range(u_cmd.shape[0]):
        code = kind[k]
        if code == 0 or t < onset[k]:
            out[k] = u_cmd[k]
        elif code == 1:
            if not is_held[k]:
                held[k] = u_cmd[k]
                is_held[k] = True
            out[k] = held[k]
        elif code == 2 or code == 3:
            out[k] = value[k]
        else:
            out[k] = effectiveness[k] * u_cmd[k]
