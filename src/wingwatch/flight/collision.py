"""Collision reward (paper eq. 22), avoidance and contact detection between UAVs.

Reward
------
Every UAV i gets a reward from its distance r_ij to each neighbour j (paper
Section 2.2.2 (4), eq. 22; its second case was lost in the extraction, see
docs/math.md):

    reward = -1                                  r < r_min
             (r - r_desire) / (r_desire - r_min)  r_min <= r <= r_desire   (-1 .. 0)
             (r - r_desire) / (r_max - r_desire)  r_desire <= r <= r_max   (0 .. 1)
             1                                   r > r_max

The paper fixes the values -1, 0, 1 and the open ranges in between but not
the shape inside them; linear is the simplest shape that meets them, and it
is continuous. At exactly r = r_min and r = r_max the continuous form takes
the saturation values -1 and 1, which the paper's half-open intervals
assign to the neighbouring case; the two differ on two points only, and a
continuous reward avoids a jump in the avoidance command.

Avoidance and detection
-----------------------
Only the negative part of the reward (a neighbour closer than r_desire)
changes the flight: follower i's reference point is moved away from every
such neighbour j,

    Delta_i = g sum_j (-reward_ij) (P_i - P_j) / r_ij          (m; g = ``avoidance_gain``)

so the push grows linearly from 0 at r_desire to g at r_min and stays g
closer in. The guidance (lateral PNG and the along-track speed law) then
steers toward the moved reference. With no neighbour inside r_desire,
Delta_i = 0 exactly and the flight is unchanged. Positive rewards (too far)
are not fed back: the slot tracking already holds the formation together,
and an attraction to neighbours would fight slots farther apart than r_desire.

A contact is a distance below the sum of the two physical radii; it is
reported once, at the first step of the contact, and again only after the
two have separated.

Examples
--------
>>> collision_reward(np.array([0.0, 5.0, 10.0, 15.0, 20.0, 40.0, 50.0]), 5.0, 15.0, 40.0).tolist()
[-1.0, -1.0, -0.5, 0.0, 0.2, 1.0, 1.0]
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["collision_reward"]


@numba.njit(cache=True, nogil=True)
def collision_reward(r, r_min, r_desire, r_max):
    """Reward of eq. 22 at distance ``r`` (m), piecewise linear between the break points.

    Written without branches, as the two linear pieces clipped to [-1, 1],
    so that a single definition serves the compiled kernels (on scalars) and
    numpy arrays alike. A jitted function rather than a numba ufunc: a
    ufunc's loop is compiled anew whenever this module is imported (about
    0.2 s, numba caches the kernel but not the loop), in every process that
    flies a formation; a jitted function is compiled (or loaded from
    numba's cache) only when first called with new argument types, and the
    kernels that call it carry its code in their own cache. Requires
    r_min < r_desire < r_max (checked by :class:`~wingwatch.flight.config.CollisionConfig`).

    Parameters
    ----------
    r : float or array
        Distance between two UAVs, m (NaN gives NaN).
    r_min, r_desire, r_max : float
        Break points of eq. 22, m.

    Returns
    -------
    float or array
        In [-1, 1]: -1 closer than r_min, 0 at r_desire, 1 beyond r_max.
    """
    closer = (r - r_desire) / (r_desire - r_min)  # the piece on [r_min, r_desire]: -1 .. 0
    farther = (r - r_desire) / (r_max - r_desire)  # the piece on [r_desire, r_max]: 0 .. 1
    return np.minimum(np.maximum(np.minimum(closer, 0.0) + np.maximum(farther, 0.0), -1.0), 1.0)
