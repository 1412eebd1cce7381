"""Compiled inner loop of the plant + distributed estimator (numba).

The simulator advances every lane (run r, agent i) of a batch through one
block of equal time steps with the exact zero-order-hold matrices (Ad, Bd)
of :meth:`IntermediateEstimator.local_dynamics`. The only coupling between
agents is the distributed output error zeta2 (eq. 10), computed from the
neighbours' zeta1 at the start of each step and held over the step, as a
digital network that exchanges output errors once per sample would.

How it is fast: the state is stored lane-last, (nz, lanes), and each step
runs over tiles of ``TILE`` lanes. A tile's sources (state, inputs, and zeta2
gathered over the CSR adjacency) are copied into a small buffer that stays in
the L1 cache. The update is then one straight-line expression per state row,
generated for the sparsity pattern of [Ad | Bd] and Cz (the plant rows do not
depend on the estimator states, on the estimator's input or on zeta2, so
about a quarter of the entries are structural zeros). With the sizes known at
compile time, the loop over the tile's lanes vectorises. Every index is an
unsigned integer (:class:`_Unsigned`): a signed index costs a wraparound
test that turns contiguous loads into gathers, which made the copies into
and out of the tile cost more than the arithmetic. The generated kernel
depends only on the model's sizes and sparsity pattern, so one compilation
serves every step length; it is cached on disk like numba's other kernels
(:func:`kernel_cache`), its source written whole or not at all: a Ctrl-C
mid-write leaves no partial file, and those a killed process left are
removed once old (:data:`STALE_PARTIAL_SECONDS`).

Like every compiled kernel of wingwatch, it releases the GIL (``nogil``):
other threads of the process run while it does (a dask worker's event loop
and heartbeats, a progress display, simulations in other threads).

Arithmetic is strict IEEE (no fastmath, no contraction into fused
multiply-adds): each lane sees the same operations in the same order
whatever the number of lanes or the block length, so results are
bit-identical across batch compositions and block sizes.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

from wingwatch.results import completed_file

__all__ = ["advance_plant_estimator", "kernel_cache", "STALE_PARTIAL_SECONDS"]

#: Lanes per tile: the tile buffers (sources + new state) x TILE doubles stay in L1.
TILE = 128

_STEPPERS: dict[tuple, object] = {}

#: Seconds after which a partial file in the kernels' cache is taken for one that a process stopped while writing
#: it (killed, or a Ctrl-C inside numba's own write) left behind, and removed: writing one takes milliseconds.
STALE_PARTIAL_SECONDS = 3600.0

#: The partial files of the kernels' cache, as globs under :func:`kernel_cache`: the sources' own
#: (``.NAME.PID.partial``; ``stepper_*.PID.tmp`` before) and numba's (``NAME.tmp.UID`` in ``__pycache__``: numba
#: removes its own when its write raises an error, not on a Ctrl-C). Nothing reads them.
_PARTIAL_GLOBS = (".stepper_*.partial", "stepper_*.tmp", "__pycache__/stepper_*.tmp.*")

#: The cache directories this process has removed the stale partial files of.
_SWEPT: set[Path] = set()


def advance_plant_estimator(z, Ad, Bd, Cz, u_applied, u_estimator, f, d, indptr, indices, weights,
                            n_agents, record_slot, records, residual_records) -> None:
    """Advance K steps in place.

    Parameters
    ----------
    z : (nz, lanes) float array
        Per-lane state [x; xhat; etahat]; lanes = runs * agents, run-major.
    Ad, Bd : (nz, nz), (nz, nv)
        ZOH matrices for the block's step length; the input vector is
        v = [u_applied (m), u_estimator (m), f (q), d (r), zeta2 (p)].
    Cz : (p, nz)
        zeta1 = Cz z = C x - C xhat.
    u_applied, u_estimator : (K, lanes, m) float arrays
        Input delivered to the plant and input told to the estimator.
    f : (K, n_agents, q)
        Additive faults, the same in every run.
    d : (K, lanes, r)
        Disturbances.
    indptr, indices : CSR pattern of the adjacency Gamma (eq. 5), shared by all runs (unsigned
        integers avoid a conversion per call).
    weights : (nnz,) or (n_runs, nnz) float array
        Gamma's entries on that pattern, the same for every run or one row
        per run (runs whose graphs have been reconfigured differently).
    n_agents : int
    record_slot : (K,) int array
        Index into ``records`` at which to store the state at the start of
        step k, or -1 to skip.
    records : (n_slots, lanes, nz)
    residual_records : (n_slots, lanes, p)
        zeta1 at the recorded instants.
    """
    M = np.hstack([Ad, Bd])
    pattern, c_pattern = M != 0.0, Cz != 0.0
    sizes = (z.shape[0], u_applied.shape[2], f.shape[2], d.shape[2], Cz.shape[0])
    key = (sizes, pattern.tobytes(), c_pattern.tobytes())
    if key not in _STEPPERS:
        _STEPPERS[key] = _compile_stepper(sizes, pattern, c_pattern)
    lane = np.arange(z.shape[1], dtype=np.uint64)
    agent, run = lane % np.uint64(n_agents), lane // np.uint64(n_agents)
    weights = np.ascontiguousarray(np.broadcast_to(weights, (z.shape[1] // n_agents, indices.shape[0])))
    K = record_slot.shape[0]
    _STEPPERS[key](z, np.ascontiguousarray(M[pattern]), np.ascontiguousarray(Cz[c_pattern]),
                   *(np.ascontiguousarray(a).reshape(K, -1) for a in (u_applied, u_estimator, f, d)),
                   agent, run, np.asarray(indptr, dtype=np.uint64), np.asarray(indices, dtype=np.uint64), weights,
                   record_slot, records, residual_records)


def _linear_form(coefficient: str, first: int, columns, operand) -> str:
    """'c[first] * operand(j0) + c[first + 1] * operand(j1) + ...' (0.0 when empty)."""
    terms = [f"{coefficient}{first + k} * {operand(j)}" for k, j in enumerate(columns)]
    return " + ".join(terms) if terms else "0.0"


class _Unsigned:
    """Names of np.uint64 constants used by the generated code, declared in its prologue.

    numba treats a signed index as possibly negative and wraps it around
    (``a[i]`` is ``a[i + len(a)]`` for ``i < 0``), which turns a contiguous
    access ``a[start + l]`` into a gather and stops the loop vectorising.
    With every index unsigned the wraparound disappears. Mixing signed and
    unsigned integers would promote to float in numba, so integer constants
    in index arithmetic go through this table too.
    """

    def __init__(self) -> None:
        self.values: set[int] = set()

    def __call__(self, value: int) -> str:
        self.values.add(int(value))
        return f"u{value}"

    def prologue(self) -> list[str]:
        return [f"    u{value} = np.uint64({value})" for value in sorted(self.values)]


def _compile_stepper(sizes, pattern: np.ndarray, c_pattern: np.ndarray):
    """Generate and compile the step loop for one model size and sparsity pattern.

    Per step: zeta2 for every lane (a sparse gather over the graph), then,
    tile by tile, the tile's sources are copied into ``src`` (rows: state,
    u_applied, u_estimator, f, d, zeta2), the straight-line update writes
    ``out``, which goes back to z and, through Cz, to zeta1. The update loop
    touches only the two tile buffers, so the compiler can vectorise it.
    """
    nz, m, q, r, p = sizes
    n_src = nz + 2 * m + q + r + p
    u = _Unsigned()

    def output_error(indent: str, target: str, state: str, offset: str) -> list[str]:
        """zeta1[offset + l, :] = Cz state[:, l], as straight-line code inside a loop over l."""
        out, first = [], 0
        for a in range(p):
            columns = np.flatnonzero(c_pattern[a])
            form = _linear_form("c", first, columns, lambda b: f"{state}[{u(b)}, l]")
            out.append(f"{indent}{target}[{offset}l, {u(a)}] = {form}")
            first += columns.size
        return out

    body = ["    for l in range(lanes):"] + output_error("        ", "zeta1", "z", "")
    body += [
        "    for k in range(n_steps):",
        "        slot = record_slot[k]",
        "        if slot >= 0:",
        "            for lane in range(lanes):",
        f"                for a in range({u(nz)}):",
        "                    records[slot, lane, a] = z[a, lane]",
        f"                for a in range({u(p)}):",
        "                    residual_records[slot, lane, a] = zeta1[lane, a]",
        f"        for start in range({u(0)}, lanes, {u(TILE)}):",
        f"            width = min({u(TILE)}, lanes - start)",
        f"            for b in range({u(nz)}):",
        "                for l in range(width):",
        "                    src[b, l] = z[b, start + l]",
    ]

    def copy_input(name: str, row: int, channels: int, channel: int) -> list[str]:
        return ["            for l in range(width):",
                f"                src[{u(row)}, l] = {name}[k, (start + l) * {u(channels)} + {u(channel)}]"]

    for c in range(m):
        body += copy_input("u_applied", nz + c, m, c) + copy_input("u_estimator", nz + m + c, m, c)
    for c in range(r):
        body += copy_input("d", nz + 2 * m + q + c, r, c)
    # f and zeta2 by agent: a gather over the graph, one lane at a time
    body += [
        "            for l in range(width):",
        "                lane = start + l",
        "                i = agent[lane]",
        "                base = lane - i",
        "                run_k = run[lane]",
    ]
    body += [f"                src[{u(nz + 2 * m + c)}, l] = f[k, i * {u(q)} + {u(c)}]" for c in range(q)]
    body += [f"                own{a} = zeta1[lane, {u(a)}]" for a in range(p)]
    body += [f"                acc{a} = 0.0" for a in range(p)]
    body += [
        f"                for e in range(indptr[i], indptr[i + {u(1)}]):",
        "                    j = base + indices[e]",
        "                    w = weights[run_k, e]",
    ]
    body += [f"                    acc{a} += w * (own{a} - zeta1[j, {u(a)}])" for a in range(p)]
    body += [f"                src[{u(nz + 2 * m + q + r + a)}, l] = acc{a}" for a in range(p)]
    body += ["            for l in range(width):"]
    body += [f"                s{j} = src[{u(j)}, l]" for j in range(n_src)]
    first = 0
    for a in range(nz):
        columns = np.flatnonzero(pattern[a])
        body.append(f"                out[{u(a)}, l] = {_linear_form('m', first, columns, lambda j: f's{j}')}")
        first += columns.size
    body += [
        f"            for b in range({u(nz)}):",
        "                for l in range(width):",
        "                    z[b, start + l] = out[b, l]",
        "            for l in range(width):",
    ]
    body += output_error("                ", "zeta1_next", "out", "start + ")
    body += ["        zeta1, zeta1_next = zeta1_next, zeta1"]
    buffers = [
        f"    zeta1 = np.empty((lanes, {u(p)}))",
        f"    zeta1_next = np.empty((lanes, {u(p)}))",
        f"    src = np.empty(({u(n_src)}, {u(TILE)}))",
        f"    out = np.empty(({u(nz)}, {u(TILE)}))",
    ]
    head = [
        "def stepper(z, mv, cv, u_applied, u_estimator, f, d, agent, run, indptr, indices, weights,",
        "            record_slot, records, residual_records):",
        "    lanes = np.uint64(z.shape[1])",
        "    n_steps = np.uint64(record_slot.shape[0])",
    ] + u.prologue() + buffers
    head += [f"    m{e} = mv[{e}]" for e in range(int(pattern.sum()))]
    head += [f"    c{e} = cv[{e}]" for e in range(int(c_pattern.sum()))]
    return _load_stepper("\n".join(head + body))


def kernel_cache() -> Path:
    """The directory of the generated kernels' sources: ``$XDG_CACHE_HOME/wingwatch/kernels`` (default
    ``~/.cache``); numba caches their machine code in its ``__pycache__``."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "wingwatch" / "kernels"


def _load_stepper(body: str):
    """Compile generated code, cached on disk across processes when the cache directory is writable.

    The source goes to :func:`kernel_cache` under a name derived from its
    hash, so that numba's own cache (``cache=True``) can key the machine code
    to a real file (:func:`_write_source`).
    """
    source = ("# generated by wingwatch.kernels\nimport numba\nimport numpy as np\n\n\n"
              f"@numba.njit(cache=True, nogil=True)\n{body}\n")
    digest = hashlib.sha256((source + numba.__version__).encode()).hexdigest()[:16]
    root = kernel_cache()
    path = root / f"stepper_{digest}.py"
    try:
        root.mkdir(parents=True, exist_ok=True)
        _remove_stale_partials(root)
        if not path.exists():
            _write_source(path, source)
        name = f"wingwatch_stepper_{digest}"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # numba's cache re-imports the module by name
        spec.loader.exec_module(module)
        return module.stepper
    except OSError:
        namespace: dict = {}
        exec(compile(source, "<wingwatch.kernels stepper>", "exec"), namespace)  # noqa: S102
        return namespace["stepper"]


def _write_source(path: Path, source: str) -> None:
    """Write a kernel's ``source`` to ``path`` whole or not at all (:func:`~wingwatch.results.completed_file`).

    Through a partial file of this process's own (several campaign workers
    may compile the same kernel at once), which a Ctrl-C or an error
    mid-write removes; one that a killed process leaves is removed once
    old (:func:`_remove_stale_partials`).
    """
    with completed_file(path, path.with_name(f".{path.name}.{os.getpid()}.partial")) as partial:
        partial.write_text(source, encoding="utf-8")


def _remove_stale_partials(root: Path, age: float = STALE_PARTIAL_SECONDS) -> None:
    """Remove the partial files of the kernels' cache ``root`` (:data:`_PARTIAL_GLOBS`) last written more than
    ``age`` seconds ago, once per process; a younger one may be another process's write in progress, and stays.

    Nothing reads them, so one left is harmless but for its bytes.
    """
    if root in _SWEPT:
        return
    _SWEPT.add(root)
    oldest = time.time() - age
    for pattern in _PARTIAL_GLOBS:
        for partial in root.glob(pattern):
            try:
                if partial.stat().st_mtime < oldest:
                    partial.unlink()
            except OSError:  # removed by another process meanwhile, or not this user's to remove
                pass
