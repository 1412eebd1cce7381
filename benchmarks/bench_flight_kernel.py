"""Throughput of the flight kernel alone (``FormationFlight.advance``), collision handling off and on.

Blocks of 33 steps of dt = 0.01 s, extras recorded one step in ten (as the
simulator cuts and records them), best of 3 repeats of 396 steps; V
formation with 10 m spacing for N = 10,000, the paper's diamond for N = 4.
Collision handling: r_min, r_desire, r_max = 2, 5, 8 m, radius 1.5 m
(brute force for N = 4, the cell grid for N = 10,000).

Reproduce:  PYTHONPATH=src python benchmarks/bench_flight_kernel.py
"""

from __future__ import annotations

import sys
import time

import numpy as np

from wingwatch.actuators import ActuatorBank
from wingwatch.flight import FlightConfig

BLOCK, BLOCKS, DT = 33, 12, 0.01


def throughput(n_agents: int, runs: int, collision: bool) -> float:
    """Agent-steps per second, best of 3."""
    formation = {"shape": "paper"} if n_agents == 4 else {"shape": "v", "spacing": 10.0}
    config = FlightConfig(formation=formation, initial_offset=(-20.0, 10.0),
                          collision={"enabled": collision, "r_min": 2.0, "r_desire": 5.0, "r_max": 8.0})
    flight = config.build(n_agents)
    flight.reset(runs, n_agents, 1, ActuatorBank({}, runs, n_agents, 1),
                 [np.random.default_rng(r) for r in range(runs)])
    record = np.arange(BLOCK) % 10 == 0
    best = np.inf
    for repeat in range(3):
        start = time.perf_counter()
        for b in range(BLOCKS):
            flight.advance((repeat * BLOCKS * BLOCK + b * BLOCK + np.arange(BLOCK)) * DT, DT, None, record=record)
        best = min(best, time.perf_counter() - start)
    return n_agents * runs * BLOCKS * BLOCK / best


def main() -> None:
    for collision in (False, True):  # warm-up: compile
        throughput(4, 2, collision)
        throughput(60, 1, collision)
    print(f"{'case':<18}{'collision off':>16}{'collision on':>16}{'ratio':>8}")
    for label, n_agents, runs in (("N=4 x 1000 runs", 4, 1000), ("N=10,000, 1 run", 10_000, 1)):
        off, on = throughput(n_agents, runs, False), throughput(n_agents, runs, True)
        print(f"{label:<18}{off:>14.2e}/s{on:>14.2e}/s{off / on:>8.2f}")
    print("(agent-steps/s of FormationFlight.advance alone)")
    print("command: PYTHONPATH=src python benchmarks/bench_flight_kernel.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
