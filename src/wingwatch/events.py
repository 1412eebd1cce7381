"""The events a simulation records: their kinds, and how one of the whole formation is filed.

Kept apart from :mod:`wingwatch.supervision` (which re-exports these
names) so that readers of results, the figure modules among them, know the
event kinds without importing the estimator stack.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Event", "EVENT_KINDS", "FORMATION_EVENT_KINDS", "FORMATION_AGENT", "isolation_detail",
           "isolated_channel"]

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
