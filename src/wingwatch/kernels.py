"""Compiled inner loop of the plant + distributed estimator (numba).

The simulator advances every lane (run r, agent i) of a batch through one
block of equal time steps with the exact zero-order-hold matrices (Ad, Bd)
of :meth:`IntermediateEstimator.local_dynamics`. The only coupling between
agents is the distributed output error zeta2 (eq. 10), computed from the
neighbours' zeta1 at the start of each step and held over the step, as a
digital network that exchanges output errors once per sample would.

Arrays are laid out lane-last ("structure of arrays") so the innermost loops
run over contiguous lanes and vectorise.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["advance_plant_estimator"]


@numba.njit(cache=True, fastmath=True)
def advance_plant_estimator(z, Ad, Bd, Cz, inputs, indptr, indices, weights, n_agents,
                            record_slot, records, residual_records):
    """Advance K steps in place.

    Parameters
    ----------
    z : (nz, lanes) float array
        Per-lane state [x; xhat; etahat]; lanes = runs * agents, run-major.
    Ad, Bd : (nz, nz), (nz, nv)
        ZOH matrices for the block's step length; the input vector is
        v = [u_applied, u_estimator, f, d, zeta2] with zeta2 last (p entries).
    Cz : (p, nz)
        zeta1 = Cz z = C x - C xhat.
    inputs : (K, nv - p, lanes)
        Exogenous part of v for every step of the block.
    indptr, indices, weights : CSR arrays of the adjacency Gamma (eq. 5).
    n_agents : int
    record_slot : (K,) int array
        Index into ``records`` at which to store the state at the start of
        step k, or -1 to skip.
    records : (n_slots, nz, lanes)
    residual_records : (n_slots, p, lanes)
        zeta1 at the recorded instants.
    """
    nz, lanes = z.shape
    p = Cz.shape[0]
    n_exo = inputs.shape[1]
    n_runs = lanes // n_agents
    zeta1 = np.empty((p, lanes))
    v = np.empty((n_exo + p, lanes))
    z_new = np.empty((nz, lanes))
    for k in range(inputs.shape[0]):
        for a in range(p):
            for lane in range(lanes):
                zeta1[a, lane] = 0.0
            for b in range(nz):
                c = Cz[a, b]
                if c != 0.0:
                    for lane in range(lanes):
                        zeta1[a, lane] += c * z[b, lane]
        slot = record_slot[k]
        if slot >= 0:
            records[slot] = z
            residual_records[slot] = zeta1
        for a in range(n_exo):
            for lane in range(lanes):
                v[a, lane] = inputs[k, a, lane]
        for run in range(n_runs):
            base = run * n_agents
            for i in range(n_agents):
                lane = base + i
                for a in range(p):
                    acc = 0.0
                    for e in range(indptr[i], indptr[i + 1]):
                        acc += weights[e] * (zeta1[a, lane] - zeta1[a, base + indices[e]])
                    v[n_exo + a, lane] = acc
        for a in range(nz):
            for lane in range(lanes):
                z_new[a, lane] = 0.0
            for b in range(nz):
                c = Ad[a, b]
                if c != 0.0:
                    for lane in range(lanes):
                        z_new[a, lane] += c * z[b, lane]
            for b in range(n_exo + p):
                c = Bd[a, b]
                if c != 0.0:
                    for lane in range(lanes):
                        z_new[a, lane] += c * v[b, lane]
        z[:, :] = z_new
