"""The events a simulation records: their kinds, and how one of the whole formation is filed.

Kept apart from :mod:`wingwatch.supervision` (which re-exports these
names) so that readers of results, the figure modules among them, know the
event kinds without importing the estimator stack.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Event", "EVENT_KINDS", "FORMATION_EVENT_KINDS", "FORMATION_AGENT", "isolation_detail",
           "isolated_channel", "crosstalk_hold_note", "crosstalk_hold", "collision_detail", "collided_with"]

#: Every kind of event the simulator and the shipped supervisors record.
EVENT_KINDS = ("fault_onset", "link_loss", "link_restored", "departure", "reconfiguration",
               "gains_reverified", "gains_uncertified", "redesign", "detection", "isolation",
               "recovery", "collision", "accommodation", "accommodation_ended", "threshold_updated",
               "common_cause_suspected")

#: The kinds of :data:`EVENT_KINDS` that concern the whole formation, not one UAV: the gain checks,
#: redesigns and detection threshold updates after a change of the graph, which hold for the estimator
#: every UAV runs, and the health monitor's hint that several UAVs' alarms may share a cause.
FORMATION_EVENT_KINDS = frozenset({"gains_reverified", "gains_uncertified", "redesign", "threshold_updated",
                                   "common_cause_suspected"})

#: The ``event_agent`` of a formation-wide event in the results (no UAV may be labelled so).
FORMATION_AGENT = "formation"


@dataclass(frozen=True)
class Event:
    """Something that happened to one UAV of one run at one time (s), or to the whole formation.

    ``agent`` is the UAV's index, or None for an event of the whole
    formation (recorded with ``event_agent`` = :data:`FORMATION_AGENT`).
    """

    time: float
    run: int
    agent: int | None
    kind: str
    detail: str = ""


#: The start of an ``isolation`` event's detail; the fault channel's name follows.
ISOLATION_PREFIX = "actuator fault on channel "

_ISOLATION_TAIL = re.compile(r" \(J / J_th = [^()]*\)$")


def isolation_detail(channel: str, ratio: float) -> str:
    """The detail of an ``isolation`` event naming the fault ``channel``, whose J is ``ratio`` times J_th.

    >>> isolation_detail("f2", 1.7634)
    'actuator fault on channel f2 (J / J_th = 1.76)'
    """
    return f"{ISOLATION_PREFIX}{channel} (J / J_th = {ratio:.3g})"


def isolated_channel(detail: str) -> str | None:
    """The fault channel an ``isolation`` event's ``detail`` names (:func:`isolation_detail`), None if it names none.

    The name is everything between the prefix and the final ``(J / J_th = ...)``, so a channel named with
    spaces, commas or parentheses of its own reads back whole.

    >>> isolated_channel("actuator fault on channel aileron (left) (J / J_th = 20)"), isolated_channel("wind")
    ('aileron (left)', None)
    """
    if not detail.startswith(ISOLATION_PREFIX):
        return None
    tail = _ISOLATION_TAIL.search(detail)
    return None if tail is None else detail[len(ISOLATION_PREFIX):tail.start()]


#: How a ``detection`` event's detail says the crosstalk rule held it back (:func:`crosstalk_hold_note`).
_HOLD = re.compile(r"; held (\S+) s by crosstalk")


def crosstalk_hold_note(seconds: float, source: str = "") -> str:
    """The note a ``detection`` event's detail ends with when the crosstalk rule held the detection back for
    ``seconds`` (s) (:class:`~wingwatch.health.CrosstalkHolds`), ``source`` saying by whose J.

    Six significant digits, so that :func:`crosstalk_hold` reads the hold back to the evaluation period of any
    run shorter than a day.

    >>> crosstalk_hold_note(2.1000000000000014, " from F1: J had to exceed 0.03 J_F1")
    '; held 2.1 s by crosstalk from F1: J had to exceed 0.03 J_F1'
    """
    return f"; held {seconds:.6g} s by crosstalk{source}"


def crosstalk_hold(detail: str) -> float:
    """How long (s) the crosstalk rule held back the detection whose event has this ``detail``
    (:func:`crosstalk_hold_note`); 0 when it says no hold.

    >>> crosstalk_hold("J = 4 > J_th = 1 (rms, 3 evaluations); held 0.5 s by crosstalk from F1: ..."), crosstalk_hold(
    ...     "J = 4 > J_th = 1 (rms, 3 evaluations)")
    (0.5, 0.0)
    """
    found = _HOLD.search(detail)
    return 0.0 if found is None else float(found.group(1))


_COLLISION = re.compile(r"^with (.+) at [^ ]+ m$")


def collision_detail(other: str, distance: float) -> str:
    """The detail of a ``collision`` event of one UAV that collided with the UAV labelled ``other``, their centres
    ``distance`` (m) apart. A collision is recorded as two events at one instant, one for each UAV, each naming
    the other (:class:`~wingwatch.collisions.CollisionMonitor`).

    >>> collision_detail("F2", 1.23456)
    'with F2 at 1.23 m'
    """
    return f"with {other} at {distance:.3g} m"


def collided_with(detail: str) -> str | None:
    """The label of the other UAV a ``collision`` event's ``detail`` names (:func:`collision_detail`), None if it
    names none.

    >>> collided_with("with F 2 at 1.23 m"), collided_with("lost its link")
    ('F 2', None)
    """
    found = _COLLISION.match(detail)
    return None if found is None else found.group(1)
