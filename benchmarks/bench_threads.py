"""Simulations in threads: two batched simulations one after the other, then in two threads at once.

The compiled kernels release the GIL (``nogil``), so the second thread runs
while the first is inside a kernel; only the Python between blocks (block
set-up, recording, the Dataset's assembly) takes turns. The baseline is the
sequential pair in the same invocation; the figure is the speed-up of the
threaded pair over it (2.0 at most on two free cores). Each simulation is the
paper's scenario with wind (N = 4, 400 s at dt = 0.01 s, Table 1 faults,
damage and wind), ``--runs`` runs batched, recorded every 1 s; numba's
compile time is excluded by a warm-up; best of ``--repeat``, taken in turn.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_threads.py [--runs 250] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from concurrent.futures import ThreadPoolExecutor

COMMAND = "PYTHONPATH=src python benchmarks/bench_threads.py"


def simulations(runs: int):
    """Two Simulations of the paper's wind scenario (seeds 1 and 2), recorded every 1 s."""
    from wingwatch.scenario import load_scenario

    base = load_scenario("paper_wind").with_overrides(control={"source": "zero"}, health={"enabled": False},
                                                       simulation={"record_dt": 1.0})
    return [base.with_overrides(seed=seed).build() for seed in (1, 2)], runs


def timed(call) -> float:
    started = time.perf_counter()
    call()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=250, help="runs batched in each simulation")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many timings of each variant")
    args = parser.parse_args()
    from threadpoolctl import threadpool_limits

    import numpy as np

    threadpool_limits(1)
    sims, runs = simulations(args.runs)
    indices = np.arange(runs)
    for sim in sims:
        sim.run(np.arange(2))  # loads (or compiles) the kernels

    def sequential():
        for sim in sims:
            sim.run(indices)

    def threaded():
        with ThreadPoolExecutor(2) as pool:
            list(pool.map(lambda sim: sim.run(indices), sims))

    best = {"sequential": float("inf"), "threaded": float("inf")}
    for _ in range(args.repeat):
        for name, call in (("sequential", sequential), ("threaded", threaded)):
            best[name] = min(best[name], timed(call))
    print(f"two simulations of {runs} batched runs of paper_wind (N = 4, 400 s, dt = 0.01 s), "
          f"{platform.machine()}, {os.cpu_count()} cores, best of {args.repeat}")
    print("| variant | wall [s] | speed-up |")
    print("|---|---|---|")
    for name in ("sequential", "threaded"):
        print(f"| {name} | {best[name]:.2f} | {best['sequential'] / best[name]:.2f} |")
    print(f"\ncommand: {COMMAND} --runs {args.runs} --repeat {args.repeat}")


if __name__ == "__main__":
    main()
