"""Throughput of the simulator with and without the formation-flight layer.

Three cases (the core benchmark's): N = 4 agents, one run; N = 4 agents x
1000 batched runs; N = 10,000 agents, one run; dt = 0.01 s, records every
0.1 s. Each case is timed twice in the same process, estimation only
(ZeroInput) and with FormationFlight as the control source, after a short
warm-up that compiles the kernels. Prints agent-steps per second and the
ratio; the goal is flight / estimation-only time <= 2.

Reproduce:  PYTHONPATH=src python benchmarks/bench_flight.py [--duration-scale 1.0] [--repeat 3] [--wind] [--collision]

``--collision`` turns on collision handling in the flight variant (reward,
avoidance and contact detection: a neighbour pass per run and step, the
cell grid for N = 10,000; r_min, r_desire, r_max = 2, 5, 8 m, below the
10 m slot spacing).

``--duration-scale`` shortens the two large cases (their simulated time is
400 s times the scale; the N = 4 single run always flies 400 s).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wingwatch.flight import FlightConfig
from wingwatch.inputs import ZeroInput
from wingwatch.presets import paper_estimator
from wingwatch.signals import DisturbanceModel, FaultSchedule, WindModel
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology


def build(n_agents: int, duration: float, flight: bool, wind: bool, collision: bool = False) -> Simulation:
    topology = Topology.paper_both_way() if n_agents == 4 else Topology.random_geometric_like(n_agents, 6.0, 1)
    if flight:
        formation = {"shape": "paper"} if n_agents == 4 else {"shape": "v", "spacing": 10.0}
        handling = {"enabled": collision, "r_min": 2.0, "r_desire": 5.0, "r_max": 8.0}
        control = FlightConfig(formation=formation, initial_offset=(-20.0, 10.0), collision=handling).build(n_agents)
    else:
        control = ZeroInput()
    return Simulation(paper_estimator(), topology, FaultSchedule(n_agents, 1),
                      DisturbanceModel(1, wind=WindModel() if wind else None), control=control,
                      duration=duration, dt=0.01, record_dt=0.1)


def timed(n_agents: int, runs: int, duration: float, flight: bool, wind: bool, repeat: int = 1,
          collision: bool = False) -> float:
    """Best of ``repeat`` wall times (s): the least disturbed by other load on the machine."""
    best = float("inf")
    for _ in range(repeat):
        sim = build(n_agents, duration, flight, wind, collision)
        start = time.perf_counter()
        sim.run(runs)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-scale", type=float, default=1.0)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many timings per variant")
    parser.add_argument("--wind", action="store_true", help="include the paper's wind model in both variants")
    parser.add_argument("--collision", action="store_true", help="collision handling on in the flight variant")
    args = parser.parse_args()
    cases = [("N=4, 1 run", 4, 1, 400.0),
             ("N=4, 1000 runs", 4, 1000, 400.0 * args.duration_scale),
             ("N=10,000, 1 run", 10_000, 1, 400.0 * args.duration_scale)]
    for flight in (False, True):  # warm-up: compile every kernel
        timed(4, 2, 1.0, flight, args.wind, collision=args.collision)
    print(f"{'case':<18}{'sim time':>10}{'estimation only':>22}{'with flight':>22}{'ratio':>8}")
    for label, n_agents, runs, duration in cases:
        steps = int(round(duration / 0.01)) * n_agents * runs
        base = timed(n_agents, runs, duration, False, args.wind, args.repeat)
        flown = timed(n_agents, runs, duration, True, args.wind, args.repeat, args.collision)
        print(f"{label:<18}{duration:>8.0f} s{base:>9.2f} s {steps / base:>8.2e}/s"
              f"{flown:>9.2f} s {steps / flown:>8.2e}/s{flown / base:>8.2f}")
    print("(agent-steps/s = agents x runs x steps / wall time; dt = 0.01 s, record_dt = 0.1 s)")


if __name__ == "__main__":
    main()
