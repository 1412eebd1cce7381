"""The paper's numerical study: model (eq. 29), gains (eq. 30), parameters (Table 2).

Source: Shen, Zhu, Wang, Chen, "Typical Fault Estimation and Dynamic Analysis
of a Leader-Follower Unmanned Aerial Vehicle Formation", International
Journal of Aerospace Engineering, 2021, Section 3.
"""

from __future__ import annotations

import numpy as np

from wingwatch.estimator import EstimatorGains, IntermediateEstimator
from wingwatch.model import LinearModel

__all__ = ["paper_model", "paper_gains", "paper_estimator", "paper_model_differences", "has_printed_gain_matrices",
           "PAPER_PARAMETERS"]

#: Table 2 of the paper (wind, PNG and observer parameters).
PAPER_PARAMETERS = {
    "constant_wind_range": (-2.0, 2.0),  # V_const = rand[-2, 2], m/s
    "static_wind_max_range": (-5.0, 5.0),  # V_smax = rand[-5, 5], m/s
    "dynamic_wind_max_range": (-15.0, 15.0),  # V_dmax = rand[-15, 15], m/s
    "t0": 5.0,  # wind speed increase time, s
    "t1": 30.0,  # wind speed decrease time, s
    "t2": 400.0,  # wind speed disappear time, s
    "png_gain": 3.0,  # N, scale factor of PNG
    "rho1": 0.5,
    "rho2": 0.5,
    "mu": 1.2,
}


def paper_model() -> LinearModel:
    """The linearized per-UAV model of eq. 29, state x = [X, Y, omega, psi].

    Units (docs/math.md): positions X, Y in m, turn rate omega in rad/s,
    heading psi in rad; u a lateral acceleration in m/s^2; d (damage and
    wind) in m/s. The paper gives none for the fault f (an actuator fault
    entering through F, not through B) nor for the outputs (y = C x adds
    positions to the heading): those stay unknown (""). The state units are
    the paper's labels for a postulated perturbation model, not the flown
    aircraft's (which the flight layer simulates): with wind, omega reaches
    about 36 "rad/s".
    """
    return LinearModel(
        A=[[-3.5, 7.0, 0.0, -3.5], [3.5, -7.0, 3.5, 0.0], [0.0, 3.5, -3.5, 0.0], [3.5, 0.0, 3.5, -3.5]],
        B=[[0.0], [3.5], [3.5], [3.5]],
        C=[[7.0, 3.5, 0.0, -7.0], [3.5, 1.75, 0.0, 3.5], [0.0, 0.0, 0.0, 3.5]],
        E=[[3.5], [3.5], [3.5], [3.5]],
        F=[[3.5], [-7.0], [3.5], [0.0]],
        state_names=("X", "Y", "omega", "psi"),
        state_units=("m", "m", "rad/s", "rad"),
        input_units=("m/s^2",),
        disturbance_units=("m/s",),
    )


def paper_model_differences(model: LinearModel) -> list[str]:
    """The names of the matrices of ``model`` (of A, B, C, E, F) that differ from eq. 29's.

    A matrix differs when its shape does, or when an entry differs by more
    than ``np.allclose``'s default tolerance (1e-8 + 1e-5 |entry|): eq. 29 is
    printed to two decimals, so rounding of a copied matrix is not a
    difference, a changed entry is. The printed gains (eq. 30) were designed
    for eq. 29 alone.

    Examples
    --------
    >>> import dataclasses
    >>> paper_model_differences(paper_model())
    []
    >>> paper = paper_model()
    >>> paper_model_differences(dataclasses.replace(paper, F=paper.B))  # the actuator channel as fault channel
    ['F']
    """
    paper = paper_model()
    return [name for name in "ABCEF" if not (getattr(model, name).shape == getattr(paper, name).shape
                                              and np.allclose(getattr(model, name), getattr(paper, name)))]


def paper_gains() -> EstimatorGains:
    """The printed estimator gains of eq. 30 with rho1 = rho2 = 0.5, mu = 1.2 (Table 2)."""
    return EstimatorGains(
        K1=[[-11.9224, 5.4709, 19.5080], [51.1084, 38.2448, -53.4466],
            [-17.5233, 71.1116, -29.4173], [-8.3095, 20.6574, 4.8709]],
        K2=[[-1.4625, 2.9249, -5.8499], [3.8633, -7.7266, 15.4532],
            [0.3167, -0.6337, 1.2671], [-0.3082, 0.6163, -1.2326]],
        K3=[[73.3798, -3.6015, -50.7336]],
        K4=[[4.7801, -9.5604, 19.1207]],
        rho1=PAPER_PARAMETERS["rho1"], rho2=PAPER_PARAMETERS["rho2"], mu=PAPER_PARAMETERS["mu"],
    )


def has_printed_gain_matrices(gains: EstimatorGains) -> bool:
    """Whether ``gains`` hold the printed K1..K4 of eq. 30 (whatever their weights rho1, rho2, mu).

    Their distributed term is inactive ([K2; K4] C = 0 to the printed digits, docs/math.md): the paper's own
    design, which a simulation of them does not warn of (:class:`~wingwatch.estimator.DegenerateGainWarning`);
    ``wingwatch check`` and the design report state it.
    """
    printed = paper_gains()
    return all(np.shape(getattr(gains, name)) == np.shape(getattr(printed, name))
               and np.array_equal(getattr(gains, name), getattr(printed, name)) for name in ("K1", "K2", "K3", "K4"))


def paper_estimator() -> IntermediateEstimator:
    """The paper's model with its printed gains."""
    return IntermediateEstimator(paper_model(), paper_gains())
