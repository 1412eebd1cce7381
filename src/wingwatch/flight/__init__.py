"""Formation flight: planar leader-follower kinematics (eq. 1) under PNG guidance (eq. 2).

- :mod:`~wingwatch.flight.formation`: slot offsets of the formation shapes;
- :mod:`~wingwatch.flight.guidance`: the PNG law and the leader's planned path;
- :mod:`~wingwatch.flight.kinematics`: unicycle kinematics with wind, speed response;
- :mod:`~wingwatch.flight.collision`: the collision reward of eq. 22;
- :mod:`~wingwatch.flight.kernel`: the compiled block time loop over all lanes
  (escape manoeuvre, collision avoidance and detection included);
- :mod:`~wingwatch.flight.source`: :class:`FormationFlight`, the control source of eq. 3;
- :mod:`~wingwatch.flight.config`: :class:`FlightConfig`, the scenario's ``[flight]`` table;
- :mod:`~wingwatch.flight.metrics`, :mod:`~wingwatch.flight.plots`: evaluation and figures.

See docs/flight.md.
"""

from wingwatch._lazy import lazy_attributes, lazy_dir

__all__ = ["FlightConfig", "FormationFlight", "load_flight_config"]

#: Imported at first use (PEP 562): the figures (:mod:`~wingwatch.flight.plots`) and metrics need
#: neither the compiled kernel nor numba.
_LAZY = {"FlightConfig": "wingwatch.flight.config", "load_flight_config": "wingwatch.flight.config",
         "FormationFlight": "wingwatch.flight.source"}

__getattr__ = lazy_attributes(__name__, _LAZY)
__dir__ = lazy_dir(globals(), __all__)
