"""The collision supervisor: records collisions and sends damaged UAVs home.

Collisions are detected by the flight layer at every step (distance between
two UAVs below the sum of their radii, Section 2.2.2 (4)); at each supervisor
instant this supervisor collects them, records a ``collision`` event for both
UAVs, marks them faulty in the health monitor, and, when the scenario says
the collided UAVs are damaged, makes them leave the formation exactly like a
communication failure does (eq. 20 -> eq. 21 rewiring, gains re-verified).
A scenario puts it before the health monitor, so that the health timeline
shows a collision at the instant that reports it.
"""

from __future__ import annotations

import copy

from wingwatch.errors import ScenarioError
from wingwatch.events import collision_detail
from wingwatch.supervision import Supervisor

__all__ = ["CollisionMonitor"]


class CollisionMonitor(Supervisor):
    """Turns the flight layer's collision reports into events and departures.

    Parameters
    ----------
    damaged_leave : bool
        True: colliding UAVs leave the formation (the leader's decision in
        the paper); False: they are undamaged and stay.
    health : HealthMonitor, optional
        Marked faulty for the colliding UAVs.
    """

    def __init__(self, damaged_leave: bool = True, health=None) -> None:
        self.damaged_leave = damaged_leave
        self.health = health

    def following(self, copies: dict[int, Supervisor]) -> "CollisionMonitor":
        """A copy that marks the copy of its health monitor, when the simulation was given one
        (:meth:`~wingwatch.health.HealthMonitor.for_start`); else this supervisor."""
        if self.health is None or id(self.health) not in copies:
            return self
        adapted = copy.copy(self)
        adapted.health = copies[id(self.health)]
        return adapted

    def reset(self, view) -> None:
        if not hasattr(view.control, "pop_collisions"):
            raise ScenarioError("collision handling needs the formation flight layer (control.source = 'flight')")
        self.count = 0

    def update(self, t: float, view) -> None:
        labels = view.labels
        for time, run, i, j, distance in view.control.pop_collisions():
            self.count += 1
            for a, b in ((i, j), (j, i)):
                view.emit(time, run, a, "collision", collision_detail(labels[b], distance))
                if self.health is not None:
                    self.health.mark(run, a)
            if self.damaged_leave:
                for a, b in ((i, j), (j, i)):
                    if a != 0 and not view.departed[run, a]:
                        view.depart(t, run, a, f"collision with {labels[b]}")
