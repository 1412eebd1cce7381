"""Benchmark: 1,000 runs of the paper's wind scenario (400 s, dt = 10 ms) with 1 and 2 local workers.

Run from the repository root:

    PYTHONPATH=src python benchmarks/bench_campaign.py [--runs 1000] [--workers 1 2] [--batch-size B]
        [--variant full] [--repeat 3]

Prints wall-clock times (total, cluster start-up, computation) and the
speed-up against one worker measured in the same invocation. With
``--repeat N`` the worker counts run N times alternately and the best of each
is kept, so that a drift of this machine's speed during the invocation biases
neither side. Results go to a
temporary directory that is removed afterwards.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time

from wingwatch.campaign import parse_campaign, run_campaign


def campaign(runs: int, variant: str):
    """The paper's wind scenario, ``runs`` seeds, metrics only.

    ``estimation``: the paper's estimation study (u = 0, no health monitor);
    ``full``: the shipped scenario (PNG formation flight and health monitor).
    """
    sweep = [] if variant == "full" else [{"path": "control.source", "values": ["zero"]},
                                          {"path": "health.enabled", "values": [False]}]
    return parse_campaign({"name": "bench_paper_wind", "scenario": "paper_wind", "runs": runs,
                           "metrics": {"disturbance_ratio": True}, "sweep": sweep})


def timed_campaign(args, workers: int):
    """(CampaignReport, total wall time s) of one campaign on ``workers`` local workers, in a temporary directory."""
    out = tempfile.mkdtemp(prefix="wingwatch-bench-")
    try:
        start = time.perf_counter()
        report = run_campaign(campaign(args.runs, args.variant), out, workers=workers, batch_size=args.batch_size)
        return report, time.perf_counter() - start
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--variant", choices=["estimation", "full"], default="estimation",
                        help="estimation: u = 0, no health monitor (the paper's study); full: as shipped")
    parser.add_argument("--repeat", type=int, default=1,
                        help="run the worker counts this many times, alternately, and keep the best of each")
    args = parser.parse_args()
    best: dict[int, tuple] = {}
    for _ in range(args.repeat):
        for workers in args.workers:
            report, total = timed_campaign(args, workers)
            if workers not in best or total < best[workers][1]:
                best[workers] = (report, total)
            print(f"  {workers} worker(s): {total:.1f} s", file=sys.stderr, flush=True)
    rows = [(workers, *best[workers]) for workers in dict.fromkeys(args.workers)]
    base = rows[0][2]
    print(f"\n{args.runs} runs of paper_wind ({args.variant}; 400 s, dt = 0.01 s), {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the end"
          + (f"; best of {args.repeat} alternating runs" if args.repeat > 1 else ""))
    print(f"| workers | batch size | batches | total [s] | start-up [s] | compute [s] | runs/s | speed-up (total) |"
          f" speed-up (compute) |")
    print("|---|---|---|---|---|---|---|---|---|")
    base_compute = rows[0][1].compute_seconds
    for workers, report, total in rows:
        print(f"| {workers} | {report.batch_size} | {report.batches} | {total:.1f} | {report.startup_seconds:.1f} | "
              f"{report.compute_seconds:.1f} | {args.runs / total:.1f} | {base / total:.2f} | "
              f"{base_compute / report.compute_seconds:.2f} |")
    print("\ncommand: PYTHONPATH=src python benchmarks/bench_campaign.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
