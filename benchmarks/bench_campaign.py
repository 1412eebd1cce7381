"""Benchmark: 1,000 runs of the paper's wind scenario (400 s, dt = 10 ms) with 1 and 2 local workers.

Run from the repository root:

    PYTHONPATH=src python benchmarks/bench_campaign.py [--runs 1000] [--workers 1 2] [--batch-size B]
        [--variant full] [--start-method auto spawn] [--repeat 3] [--machine]

Each campaign runs in a fresh Python process, as ``wingwatch campaign run``
would: its time is that of :func:`~wingwatch.campaign.run_campaign` (the
embedded cluster's start, the batches, its close), the process's imports
before the call excluded (printed apart). Prints wall-clock times (total,
start-up, computation) and the speed-up against the first worker count
measured in the same invocation, per start method. With ``--repeat N`` the
configurations run N times in turn and the best of each is kept, so that a
drift of this machine's speed during the invocation biases none of them;
the speed-up within each round (its campaigns back to back) and the
median of those are printed too.
With ``--machine``, each round also times the two-worker campaign's batches
in plain processes without dask, one alone and then two started together
(each with half the batches): how much a batch slows down when both cores
work bounds the computation's speed-up whatever runs the batches.
"batch wall/CPU" is the batches' wall time over the time their threads ran
(1 when nothing else took a worker's core), "other CPU" the CPU seconds of
the campaign's processes outside the batches (the calling process, with the
scheduler and the nannies, and the workers' event loops; start-up included).
Results go to a temporary directory that is removed afterwards.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


def campaign(runs: int, variant: str):
    """The paper's wind scenario, ``runs`` seeds, metrics only.

    ``estimation``: the paper's estimation study (u = 0, no health monitor);
    ``full``: the shipped scenario (PNG formation flight and health monitor).
    """
    from wingwatch.campaign import parse_campaign

    sweep = [] if variant == "full" else [{"path": "control.source", "values": ["zero"]},
                                          {"path": "flight", "values": [None]},
                                          {"path": "health.enabled", "values": [False]}]
    return parse_campaign({"name": "bench_paper_wind", "scenario": "paper_wind", "runs": runs,
                           "metrics": {"disturbance_ratio": True}, "sweep": sweep})


def plan_batch_size(args, workers: int) -> int:
    """The batch size a campaign of ``workers`` workers uses (the default of :class:`CampaignPlan`)."""
    from wingwatch.campaign.plan import plan_campaign

    return plan_campaign(campaign(args.runs, args.variant)).default_batch_size(workers)


def one_campaign(runs: int, variant: str, workers: int, start_method: str, batch_size: int | None) -> dict:
    """Run one campaign in this (fresh) process; its times in seconds and the start method used."""
    started = time.perf_counter()
    from wingwatch.campaign import run_campaign

    imported = time.perf_counter()
    before = processes_cpu()
    out = tempfile.mkdtemp(prefix="wingwatch-bench-")
    try:
        report = run_campaign(campaign(runs, variant), out, workers=workers, start_method=start_method,
                              batch_size=batch_size)
        total = time.perf_counter() - imported
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {"total": total, "imports": imported - started, "startup": report.startup_seconds,
            "compute": report.compute_seconds, "batch_size": report.batch_size, "batches": report.batches,
            "method": report.start_method, "wall_per_cpu": report.batch_wall_seconds / report.batch_cpu_seconds,
            "other_cpu": processes_cpu() - before - report.batch_cpu_seconds}


def processes_cpu() -> float:
    """CPU seconds of this process and of its children that have ended (the embedded cluster's workers)."""
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def plain_batches(runs: int, variant: str, batch_size: int, n_batches: int) -> None:
    """The machine's own baseline: ``n_batches`` batches in this plain process, no dask; prints seconds (JSON).

    A first batch loads the kernels; then the process says ``ready`` and
    waits for a line on stdin, so that two such processes can be started
    together, and times the others.
    """
    from threadpoolctl import threadpool_limits

    from wingwatch.campaign.batch import run_batch
    from wingwatch.campaign.execute import _task
    from wingwatch.campaign.plan import plan_campaign

    threadpool_limits(1)
    plan = plan_campaign(campaign(runs, variant))
    tasks = [_task(plan, batch) for batch in plan.batches(batch_size, {})[:n_batches + 1]]
    run_batch(tasks[0])
    print("ready", flush=True)
    sys.stdin.readline()
    started = time.perf_counter()
    for task in tasks[1:]:
        run_batch(task)
    print(json.dumps({"seconds": time.perf_counter() - started}), flush=True)


def machine_baseline(args, batch_size: int, n_batches: int) -> dict:
    """Seconds for ``n_batches`` batches in one plain process alone, and in each of two started together."""
    command = [sys.executable, __file__, "--plain", str(batch_size), str(n_batches), "--runs", str(args.runs),
               "--variant", args.variant]

    def together(count: int) -> list[float]:
        processes = [subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
                     for _ in range(count)]
        for process in processes:
            if process.stdout.readline().strip() != "ready":
                raise SystemExit(f"the plain batches failed: {process.communicate()}")
        for process in processes:
            process.stdin.write("go\n")
            process.stdin.flush()
        return [json.loads(process.communicate()[0].strip().splitlines()[-1])["seconds"] for process in processes]

    return {"alone": together(1)[0], "paired": max(together(2))}


def measured(args, workers: int, start_method: str) -> dict:
    """:func:`one_campaign` in a fresh interpreter."""
    command = [sys.executable, __file__, "--one", str(workers), start_method, "--runs", str(args.runs),
               "--variant", args.variant] + ([] if args.batch_size is None else ["--batch-size", str(args.batch_size)])
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"the campaign with {workers} worker(s), {start_method}, failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def print_round_speed_ups(args, rounds: list[dict[tuple[str, int], float]]) -> None:
    """The total's speed-up against the first worker count within each round, and their median.

    The campaigns of a round run one after the other, so a drift of the
    machine's speed between rounds cancels in their ratio, which the best
    of each configuration over all rounds does not ensure.
    """
    for method in args.start_method:
        for workers in args.workers[1:]:
            ratios = [done[method, args.workers[0]] / done[method, workers] for done in rounds]
            print(f"\nSpeed-up of the total, {args.workers[0]} -> {workers} workers ({method}), per round: "
                  f"{', '.join(f'{r:.2f}' for r in ratios)}; median {statistics.median(ratios):.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--variant", choices=["estimation", "full"], default="estimation",
                        help="estimation: u = 0, no health monitor (the paper's study); full: as shipped")
    parser.add_argument("--start-method", nargs="+", default=["auto"],
                        help="how the embedded cluster starts its workers (auto, fork, forkserver, spawn)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="run the configurations this many times, in turn, and keep the best of each")
    parser.add_argument("--machine", action="store_true",
                        help="also time the campaign's batches in plain processes, one alone and two together "
                             "(no dask): the speed-up this machine itself allows")
    parser.add_argument("--one", nargs=2, metavar=("WORKERS", "START_METHOD"), help=argparse.SUPPRESS)
    parser.add_argument("--plain", nargs=2, type=int, metavar=("BATCH_SIZE", "BATCHES"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one_campaign(args.runs, args.variant, int(args.one[0]), args.one[1], args.batch_size)))
        return
    if args.plain:
        plain_batches(args.runs, args.variant, *args.plain)
        return
    configurations = [(method, workers) for method in args.start_method for workers in args.workers]
    best: dict[tuple[str, int], dict] = {}
    machine: dict[str, float] = {}
    ceilings: list[float] = []  # per round: 2 x (one process alone) / (each of two together)
    rounds: list[dict[tuple[str, int], float]] = []  # per round: each configuration's total, s
    for _ in range(args.repeat):
        if args.machine:  # half the batches of the two-worker campaign, in each of the two plain processes
            size = args.batch_size or plan_batch_size(args, 2)
            reading = machine_baseline(args, size, max(1, -(-args.runs // size) // 2))
            machine = {key: min(value, machine.get(key, value)) for key, value in reading.items()}
            ceilings.append(2 * reading["alone"] / reading["paired"])
            print(f"  plain processes, {size}-run batches: alone {reading['alone']:.1f} s, two together "
                  f"{reading['paired']:.1f} s", file=sys.stderr, flush=True)
        rounds.append({})
        for method, workers in configurations:
            result = measured(args, workers, method)
            rounds[-1][method, workers] = result["total"]
            if (method, workers) not in best or result["total"] < best[method, workers]["total"]:
                best[method, workers] = result
            print(f"  {workers} worker(s), {method} ({result['method']}): {result['total']:.1f} s",
                  file=sys.stderr, flush=True)
    print(f"\n{args.runs} runs of paper_wind ({args.variant}; 400 s, dt = 0.01 s), "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f} at the end; each campaign in a fresh process"
          + (f"; best of {args.repeat} runs in turn" if args.repeat > 1 else ""))
    print("| start method | workers | batch size | batches | total [s] | start-up [s] | compute [s] | runs/s |"
          " speed-up (total) | speed-up (compute) | imports before [s] | batch wall/CPU | other CPU [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for method in args.start_method:
        base = best[method, args.workers[0]]
        for workers in args.workers:
            r = best[method, workers]
            print(f"| {method} ({r['method']}) | {workers} | {r['batch_size']} | {r['batches']} | {r['total']:.1f} | "
                  f"{r['startup']:.1f} | {r['compute']:.1f} | {args.runs / r['total']:.1f} | "
                  f"{base['total'] / r['total']:.2f} | {base['compute'] / r['compute']:.2f} | {r['imports']:.1f} | "
                  f"{r['wall_per_cpu']:.3f} | {r['other_cpu']:.2f} |")
    if args.repeat > 1:
        print_round_speed_ups(args, rounds)
    if machine:
        print(f"\nThis machine's own ceiling (plain processes, no dask, the two-worker campaign's batches split in "
              f"two): one process alone {machine['alone']:.2f} s, each of two together {machine['paired']:.2f} s, "
              f"so at most {2 * machine['alone'] / machine['paired']:.2f}x for the computation (per round, "
              f"alone and together one after the other: {', '.join(f'{c:.2f}' for c in ceilings)})")
    print("\ncommand: PYTHONPATH=src python benchmarks/bench_campaign.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
