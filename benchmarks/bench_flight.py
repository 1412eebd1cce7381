"""Throughput of the simulator with and without the formation-flight layer.

The three cases of the core benchmark (``bench_simulator.py``: Table 1
faults, component damage and wind, dt = 0.01 s): N = 4 agents, one run,
recorded every 0.1 s; N = 4 agents x 1000 batched runs, every 1 s;
N = 10,000 agents on a sparse random graph, one run, every 4 s. Each case is
timed in the same process estimation only (ZeroInput, as in the core
benchmark) and with FormationFlight as the control source, alternately, best of
``--repeat`` (at least 10 for the 20-40 ms single run of four UAVs) after a
short warm-up that compiles the kernels. Prints
agent-steps per second and the ratio; the goal is flight / estimation-only
time <= 2.

Reproduce:  PYTHONPATH=src python benchmarks/bench_flight.py [--duration-scale 1.0] [--repeat 3] [--calm] [--collision]

``--calm`` switches damage and wind off in both variants (the flight layer
then has no wind to fly in). ``--collision`` turns on collision handling in
the flight variant (reward, avoidance and contact detection: a neighbour
pass per step over all runs, the cell grid for N = 10,000; r_min, r_desire, r_max
= 2, 5, 8 m, below the 10 m slot spacing). ``--duration-scale`` shortens the
two large cases (their simulated time is 400 s times the scale; the N = 4
single run always flies 400 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from bench_simulator import CASES, paper_simulation

from wingwatch.flight import FlightConfig
from wingwatch.signals import DisturbanceModel


def build(n_agents: int, duration: float, flight: bool, calm: bool = False, collision: bool = False,
          record_dt: float = 0.1):
    """The core benchmark's simulation, flown by FormationFlight when ``flight``."""
    sim = paper_simulation(n_agents, record_dt, duration=duration)
    if calm:
        sim = dataclasses.replace(sim, disturbances=DisturbanceModel(1))
    if flight:
        formation = {"shape": "paper"} if n_agents == 4 else {"shape": "v", "spacing": 10.0}
        handling = {"enabled": collision, "r_min": 2.0, "r_desire": 5.0, "r_max": 8.0}
        control = FlightConfig(formation=formation, initial_offset=(-20.0, 10.0), collision=handling).build(n_agents)
        sim = dataclasses.replace(sim, control=control)
    return sim


def timed_pair(n_agents: int, runs: int, duration: float, calm: bool, repeat: int = 1,
               collision: bool = False, record_dt: float = 0.1) -> tuple[float, float]:
    """Best of ``repeat`` wall times (s) of estimation only and with flight, the two timed alternately.

    Alternating puts both variants through the same phases of this
    machine's drifting speed, so their ratio is not biased by it; the best
    of each is the least disturbed by other load.
    """
    best = {False: float("inf"), True: float("inf")}
    for _ in range(repeat):
        for flight in (False, True):
            sim = build(n_agents, duration, flight, calm, collision, record_dt)
            start = time.perf_counter()
            sim.run(runs)
            best[flight] = min(best[flight], time.perf_counter() - start)
    return best[False], best[True]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-scale", type=float, default=1.0)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many timings per variant")
    parser.add_argument("--calm", action="store_true", help="no damage and no wind in either variant")
    parser.add_argument("--collision", action="store_true", help="collision handling on in the flight variant")
    args = parser.parse_args()
    timed_pair(4, 2, 1.0, args.calm, collision=args.collision)  # warm-up: compile every kernel
    print(f"{'case':<34}{'sim time':>10}{'estimation only':>22}{'with flight':>22}{'ratio':>8}")
    for name, case in CASES.items():
        n_agents, runs = case["n_agents"], case["runs"]
        duration = 400.0 if name == "a" else 400.0 * args.duration_scale
        steps = int(round(duration / 0.01)) * n_agents * runs
        # one run of four UAVs takes 20-40 ms, where this machine's noise is a large part: best of at least 10
        repeat = max(args.repeat, 10) if runs * n_agents < 100 else args.repeat
        base, flown = timed_pair(n_agents, runs, duration, args.calm, repeat, args.collision, case["record_dt"])
        print(f"{case['label']:<34}{duration:>8.0f} s{base:>9.2f} s {steps / base:>8.2e}/s"
              f"{flown:>9.2f} s {steps / flown:>8.2e}/s{flown / base:>8.2f}")
    print("(agent-steps/s = agents x runs x steps / wall time; dt = 0.01 s)")
    print("command: PYTHONPATH=src python benchmarks/bench_flight.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
