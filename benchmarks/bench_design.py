"""Design time against formation size: decoupled two-corner LMI vs a centralized LMI.

Reproduce with

    PYTHONPATH=src python benchmarks/bench_design.py

For each N the decoupled design computes the ends of the Laplacian spectrum
(sparse Lanczos beyond 2000 agents), solves the LMI at the region's corners
and verifies the gains (at every eigenvalue for N <= 100, by a 64-point
sweep of the certified interval otherwise). The baseline, in the same run,
is one LMI on the whole N-agent error system (block-diagonal Lyapunov matrix
I_N kron P), which is equivalent for undirected graphs but grows with N.
Times are wall-clock medians of ``--repeat`` runs after one warm-up design
(cvxpy's import, about 1-2 s, is not counted).
"""

from __future__ import annotations

import os

# one BLAS thread: on a shared 2-core machine, threaded LAPACK on a 1000 x 1000
# eigenproblem was 50x slower than single-threaded (oversubscription)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from wingwatch.design import DesignOptions, SpectrumRegion, centralized_design, synthesize_gains  # noqa: E402
from wingwatch.presets import paper_model  # noqa: E402
from wingwatch.topology import Topology  # noqa: E402


def directed_graph(n: int, seed: int) -> Topology:
    """A directed ring plus random directed chords: every follower is reachable from the leader."""
    rng = np.random.default_rng(seed)
    idx = np.arange(n)
    ring = np.column_stack([(idx + 1) % n, idx])  # agent k+1 receives from agent k
    chords = rng.integers(0, n, size=(2 * n, 2))
    chords = chords[chords[:, 0] != chords[:, 1]]
    return Topology.from_edges(n, np.vstack([ring, chords]), directed=True)


def time_design(model, topology, options, repeat):
    """Median wall time of spectrum + synthesis + verification, with the last result."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = synthesize_gains(model, topology, options)
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 64, 256, 1024, 4096, 10000])
    parser.add_argument("--central", type=int, nargs="+", default=[4, 8, 16, 32])
    parser.add_argument("--central-budget", type=float, default=60.0,
                        help="skip larger centralized sizes once one takes longer than this (s)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    model, options = paper_model(), DesignOptions()
    synthesize_gains(model, Topology.paper_both_way(), options)  # warm-up: imports, caches

    print(f"# wingwatch gain design benchmark ({platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, solver {options.solver})")
    print("# command: PYTHONPATH=src python benchmarks/bench_design.py " + " ".join(sys.argv[1:]))
    print()
    print("## decoupled LMI at the corners of the certified spectrum region")
    print(f"{'graph':<12}{'N':>7}{'region':>30}{'LMI rows':>10}{'gamma':>10}{'solve s':>9}"
          f"{'total s':>9}{'verified':>10}")
    rows = {}
    for kind in ("undirected", "pinned", "directed"):
        for n in args.sizes:
            if kind == "undirected":
                topo, opts = Topology.random_geometric_like(n, 6.0, seed=n), options
            elif kind == "pinned":
                base = Topology.random_geometric_like(n, 6.0, seed=n)
                pin = np.zeros(n)
                pin[:: max(1, n // 10)] = 1.0  # about 10 % of agents hear the leader
                topo, opts = Topology(base.adjacency_sparse, pinning=pin), DesignOptions(pinned=True)
            else:
                topo, opts = directed_graph(n, seed=n), options
            total, result = time_design(model, topo, opts, args.repeat)
            rows[(kind, n)] = total
            region = result.info.region
            text = (f"[{region.vertices[0].real:.3g}, {region.vertices[1].real:.3g}]" if region.is_interval
                    else f"{region.vertices.size}-gon")
            print(f"{kind:<12}{n:>7}{text:>30}{result.info.lmi_size:>10}{result.gamma:>10.4g}"
                  f"{result.info.solve_time:>9.3f}{total:>9.3f}{str(result.verification.ok):>10}",
                  flush=True)
    for kind in ("undirected", "pinned", "directed"):
        small, large = rows[(kind, args.sizes[0])], rows[(kind, args.sizes[-1])]
        print(f"{kind}: N = {args.sizes[-1]} takes {large:.3f} s, {large / small:.2f} x N = {args.sizes[0]}")

    print()
    print("## baseline: centralized LMI on the whole N-agent error system (undirected graphs)")
    print(f"{'N':>5}{'LMI rows':>10}{'gamma':>10}{'solve s':>10}{'decoupled gamma':>17}{'status':>12}")
    for n in args.central:
        topo = Topology.paper_both_way() if n == 4 else Topology.random_geometric_like(n, 4.0, seed=n)
        region_result = synthesize_gains(model, SpectrumRegion.from_topology(topo), options)
        out = centralized_design(model, topo, options)
        rows_central = n * (5 + 2 + 1) + 2 * n * 5 + n * 5
        gamma = float("nan") if out["gamma"] is None else out["gamma"]
        print(f"{n:>5}{rows_central:>10}{gamma:>10.4g}{out['solve_time']:>10.3f}"
              f"{region_result.info.solver_gamma:>17.4g}{out['status']:>12}", flush=True)
        if out["solve_time"] > args.central_budget:
            print(f"# stopping: N = {n} took longer than {args.central_budget:g} s")
            break


if __name__ == "__main__":
    main()
