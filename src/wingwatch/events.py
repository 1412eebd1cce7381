"""The events a simulation records: their kinds, and how one of the whole formation is filed.

Kept apart from :mod:`wingwatch.supervision` (which re-exports these
names) so that readers of results, the figure modules among them, know the
event kinds without importing the estimator stack.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Event", "EVENT_KINDS", "FORMATION_EVENT_KINDS", "FORMATION_AGENT"]

#: Every kind of event the simulator and the shipped supervisors record.
EVENT_KINDS = ("fault_onset", "link_loss", "link_restored", "departure", "reconfiguration",
               "gains_reverified", "gains_uncertified", "redesign", "detection", "isolation",
               "recovery", "collision", "accommodation", "threshold_updated")

#: The kinds of :data:`EVENT_KINDS` that concern the whole formation, not one UAV: the gain checks,
#: redesigns and detection threshold updates after a change of the graph, which hold for the estimator
#: every UAV runs.
FORMATION_EVENT_KINDS = frozenset({"gains_reverified", "gains_uncertified", "redesign", "threshold_updated"})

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
