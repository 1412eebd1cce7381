"""Drive FormationFlight.advance directly (no estimator) for the flight tests."""

from __future__ import annotations

import numpy as np

from wingwatch.actuators import ActuatorBank
from wingwatch.flight import FlightConfig


def fly(config: FlightConfig, n_agents: int = 4, duration: float = 60.0, dt: float = 0.01, wind=None,
        failures=None, n_runs: int = 1, seed: int = 0, blocks: int = 1):
    """Fly ``duration`` s; return (flight, u_cmd (K,R,N), u_applied (K,R,N), extra dict of (K,R,N), times).

    ``wind`` is None, a constant (2,) vector for every UAV, an (N, 2) array of
    per-UAV constant winds, or a callable times -> (K, R, N, 2).
    """
    flight = config.build(n_agents)
    bank = ActuatorBank(failures or {}, n_runs, n_agents, 1)
    flight.reset(n_runs, n_agents, 1, bank, [np.random.default_rng([seed, r]) for r in range(n_runs)])
    times = np.arange(int(round(duration / dt))) * dt
    parts = []
    for chunk in np.array_split(times, blocks):
        if wind is None:
            w = None
        elif callable(wind):
            w = wind(chunk)
        else:
            w = np.broadcast_to(np.asarray(wind, dtype=float), (chunk.size, n_runs, n_agents, 2)).copy()
        parts.append(flight.advance(chunk, dt, w))
    u_cmd = np.concatenate([p.u_cmd[..., 0] for p in parts])
    u_app = np.concatenate([p.u_applied[..., 0] for p in parts])
    extra = {name: np.concatenate([p.extra[name] for p in parts]) for name in parts[0].extra}
    return flight, u_cmd, u_app, extra, times


def slot_error(extra) -> np.ndarray:
    """|e_F| (K, R, N) in m."""
    return np.hypot(extra["slot_error_x"], extra["slot_error_y"])


def parting_collisions(**changes):
    """The collision scenario without avoidance and with a constant wind drawn per run and per UAV: F1 and F2
    touch at different times in different runs (or not at all), so the runs' graphs part."""
    from wingwatch.scenario import load_scenario

    base = load_scenario("collision")
    flight = {**base.flight, "collision": {**base.flight["collision"], "avoidance_gain": 0.0}}
    wind = {"enabled": True, "t0": 0.0, "constant_range": [-3.0, 3.0], "static_max_range": [0.0, 0.0],
            "dynamic_max_range": [0.0, 0.0], "shared": False, "direction_deg": 0.0}
    simulation = {**base.simulation.model_dump(), "duration": 5.0, **changes.pop("simulation", {})}
    return base.with_overrides(simulation=simulation, flight=flight,
                               disturbances={**base.disturbances.model_dump(), "wind": wind}, **changes)
