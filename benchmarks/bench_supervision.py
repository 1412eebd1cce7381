"""Benchmark: a passive health monitor (long blocks, instants sampled) against blocks cut at every instant.

The shipped ``paper_wind`` (PNG flight, wind, health monitor every 0.1 s),
a batch of runs simulated in one process twice per repeat, alternately: with
the monitor as shipped (passive: it only watches, so the simulator runs long
blocks and hands it the sampled instants afterwards) and with the same
monitor declared active (the simulator then ends a block at each of its
instants, as before session 5). Best of ``--repeat`` per variant; the two
give bit-identical results (checked here on the health timeline).

Reproduce:  PYTHONPATH=src python benchmarks/bench_supervision.py [--runs 200] [--duration 400] [--repeat 3]
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time

import numpy as np

from wingwatch.health import HealthMonitor
from wingwatch.scenario import load_scenario


class ActiveHealthMonitor(HealthMonitor):
    """The health monitor declared active: blocks end at each of its instants."""

    passive = False


def simulation(duration: float, active: bool):
    """The shipped paper_wind for ``duration`` s, its health monitor passive (as shipped) or declared active."""
    sim = load_scenario("paper_wind").with_overrides(simulation={"duration": duration}).build()
    if not active:
        return sim
    monitor = next(s for s in sim.supervisors if isinstance(s, HealthMonitor))
    active_copy = copy.copy(monitor)  # every setting of the shipped monitor, whatever they are
    active_copy.__class__ = ActiveHealthMonitor
    return dataclasses.replace(sim, supervisors=[active_copy if s is monitor else s for s in sim.supervisors])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--duration", type=float, default=400.0, help="simulated time per run (s)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    simulation(1.0, False).run(2)  # compile or load the kernels
    best, health = {False: np.inf, True: np.inf}, {}
    for _ in range(args.repeat):
        for active in (False, True):
            sim = simulation(args.duration, active)
            start = time.perf_counter()
            ds = sim.run(args.runs, variables=("f", "f_hat"))
            best[active] = min(best[active], time.perf_counter() - start)
            health[active] = ds["health"].values
    identical = np.array_equal(health[False], health[True])
    print(f"paper_wind, {args.runs} runs of {args.duration:g} s (dt = 0.01 s, health monitor every 0.1 s), "
          f"best of {args.repeat}")
    print("| health monitor | wall [s] | x passive |")
    print("|---|---|---|")
    print(f"| passive (long blocks, instants sampled) | {best[False]:.2f} | 1.00 |")
    print(f"| active (a block cut at every instant) | {best[True]:.2f} | {best[True] / best[False]:.2f} |")
    print(f"health timelines identical: {identical}")
    print("\ncommand: PYTHONPATH=src python benchmarks/bench_supervision.py "
          f"--runs {args.runs} --duration {args.duration:g} --repeat {args.repeat}")


if __name__ == "__main__":
    main()
