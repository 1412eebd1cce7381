"""Benchmark: one campaign batch of the paper's wind scenario (125 runs, 400 s, dt = 10 ms), in this process.

The computation a campaign worker does per batch (:func:`~wingwatch.campaign.batch.run_batch`), without
dask: the simulation with formation flight and health monitor, and the batch's metrics. The first batch
loads the compiled kernels and is not counted; prints the best of the next ``--batches`` (seconds).

Two versions of the code compared, alternating, in fresh processes (a change's cost on the hot path):

    for i in 1 2 3 4; do
      PYTHONPATH=/path/to/old/src python benchmarks/bench_batch.py
      PYTHONPATH=src python benchmarks/bench_batch.py
    done
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch-size", type=int, default=125)
    parser.add_argument("--batches", type=int, default=3, help="batches timed after the first (default 3)")
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_campaign import campaign
    from threadpoolctl import threadpool_limits

    from wingwatch.campaign.batch import run_batch
    from wingwatch.campaign.execute import _task
    from wingwatch.campaign.plan import plan_campaign

    threadpool_limits(1)
    plan = plan_campaign(campaign(1000, "full"))
    tasks = [_task(plan, batch) for batch in plan.batches(args.batch_size, {})[:args.batches + 1]]
    run_batch(tasks[0])
    seconds = []
    for task in tasks[1:]:
        started = time.perf_counter()
        run_batch(task)
        seconds.append(time.perf_counter() - started)
    import wingwatch

    print(f"{args.batch_size}-run batch of paper_wind (full), wingwatch {wingwatch.__version__} from "
          f"{Path(wingwatch.__file__).parent}: best of {len(seconds)} {min(seconds):.3f} s "
          f"(all: {', '.join(f'{s:.3f}' for s in seconds)})")
    print("command: PYTHONPATH=src python benchmarks/bench_batch.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
