"""Round-off on an open-loop unstable plant (wingwatch.roundoff): the warnings at build and run time against the
growth of the simulated states and the fault estimation error measured."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from wingwatch.design import synthesize_gains
from wingwatch.estimator import IntermediateEstimator
from wingwatch.inputs import SignalInput, ZeroInput
from wingwatch.model import LinearModel
from wingwatch.roundoff import RoundOffWarning
from wingwatch.scenario import load_scenario
from wingwatch.signals import DisturbanceModel, FaultSchedule, Step
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology

EPS = np.finfo(float).eps
#: Upper triangular: its eigenvalues are its diagonal, one unstable (0.5 1/s).
UNSTABLE_A = [[0.5, 1, 0, 0], [0, -0.5, 1, 0], [0, 0, -2, 1], [0, 0, 0, -3]]
X0 = [0.1, 0.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def unstable_estimator():
    """Designed (and verified) gains for the unstable plant on a ring of 6, one fault channel F = e3."""
    model = LinearModel(UNSTABLE_A, [[0], [0], [0], [1]], [[1, 0, 0, 0], [0, 0, 1, 0]], E=[[0], [1], [0], [0]],
                        F=[[0], [0], [1], [0]])
    topology = Topology.family("ring", 6)
    return IntermediateEstimator(model, synthesize_gains(model, topology).gains), topology


def _simulation(unstable_estimator, duration: float, control=None) -> tuple[Simulation, list]:
    """A unit step fault on F1 from 0 s, x(0) = X0, built while recording the warnings."""
    estimator, topology = unstable_estimator
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = Simulation(estimator, topology, FaultSchedule(6, 1, {1: [(0, Step(1.0, 0.0))]}), DisturbanceModel(1),
                         control=control or ZeroInput(), duration=duration, dt=0.01, record_dt=0.1,
                         initial_state=X0)
    return sim, [w for w in caught if issubclass(w.category, RoundOffWarning)]


def test_the_build_warns_of_the_unstable_eigenvalue_and_predicts_when_round_off_swamps_the_estimates(
        unstable_estimator):
    """|x| ~ (|x(0)| + largest |f|) exp(0.5 t) reaches 1e-3 |f| / eps at t = ln(1e-3 / (eps 1.1)) / 0.5: the
    estimates converge in a run that ends before, not in one that ends after."""
    predicted = math.log(1e-3 / EPS / 1.1) / 0.5
    short, said = _simulation(unstable_estimator, 20.0)
    assert len(said) == 1
    message = str(said[0].message)
    assert message.startswith("the plant is open-loop unstable (eigenvalues of A 0.5 1/s) and the control source "
                              "ZeroInput feeds no state back, so |x| grows like exp(0.5 t) from about 1.1.")
    assert f"(|x| = {1e-3 / EPS:.2g}) at roughly t = {predicted:.3g} s, after the run of 20 s" in message
    assert short.estimates_converge
    long, said = _simulation(unstable_estimator, 100.0)
    assert f"at roughly t = {predicted:.3g} s, within the run of 100 s" in str(said[0].message)
    assert long.estimates_converge is False


def test_an_open_loop_signal_warns_and_a_source_that_may_feed_back_is_left_to_the_run(unstable_estimator):
    assert len(_simulation(unstable_estimator, 20.0, SignalInput(lambda t: 0 * t))[1]) == 1

    class Feedback(ZeroInput):
        open_loop = False  # claims nothing: it could stabilise the plant

    assert _simulation(unstable_estimator, 20.0, Feedback())[1] == []


def test_the_run_warns_once_when_the_state_passes_the_limit_naming_it_and_the_error_is_the_round_off(
        unstable_estimator):
    """The run-time warning at the first record where max |x| > 1e-3 / eps (unit fault), naming the state, UAV
    and value found there; the fault estimation error measured is the round-off: between 1e-4 and 2 times
    eps max |x| at every record from 30 s on, until it is 1e4 times the fault at 100 s."""
    sim, _ = _simulation(unstable_estimator, 100.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = sim.run()
    said = [str(w.message) for w in caught if issubclass(w.category, RoundOffWarning)]
    x = np.abs(ds["x"].values)  # (time, agent, state)
    first = int(np.flatnonzero(x.max(axis=(1, 2)) > 1e-3 / EPS)[0])
    agent, state = np.unravel_index(int(np.argmax(x[first])), x[first].shape)
    value = ds["x"].values[first, agent, state]
    assert said == [f"by t = {ds.time.values[first]:.6g} s the plant state x ({ds.state.values[state]}) of UAV "
                    f"{ds.agent.values[agent]} in run 0 reached {value:.3g}: the estimates, computed from x and x_hat "
                    "in absolute coordinates (f_hat = eta_hat + S x_hat), now carry round-off of about eps |x| = "
                    f"{EPS * abs(value):.2g}, beyond 0.001 of the fault scale 1, and lose their digits from here on; "
                    "the plant is growing unbounded: stabilise it (a control source that feeds the state back) or "
                    "keep the run shorter"]
    error = np.abs(ds["f_hat"] - ds["f"]).max(("agent", "fault")).values
    ratio = (error / (EPS * x.max(axis=(1, 2))))[ds.time.values >= 30]
    assert 1e-4 < ratio.min() and ratio.max() < 2 and 1e-2 < np.median(ratio) < 1
    assert error[-1] > 1e4


def test_a_stable_plant_gives_no_round_off_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RoundOffWarning)
        sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 30.0}).build()
        sim.run()
    assert sim.estimates_converge


class _CountingFaults:
    """A fault schedule of ``n_agents`` UAVs and one channel, f = sin(t) on UAV k scaled by k (the largest |f| is
    n_agents - 1 near t = pi / 2), that keeps the most times it was asked for at once."""

    def __init__(self, n_agents: int, nan_at: float | None = None) -> None:
        self.n_agents, self.most_times, self.nan_at = n_agents, 0, nan_at

    def event_times(self) -> list[float]:
        return [np.pi / 2]

    def values(self, times: np.ndarray) -> np.ndarray:
        self.most_times = max(self.most_times, times.size)
        out = np.sin(times)[:, None, None] * np.arange(self.n_agents)[None, :, None]
        if self.nan_at is not None:
            out[times == self.nan_at] = np.nan
        return out


def test_the_largest_fault_is_sampled_a_bounded_chunk_of_times_at_a_time():
    """All 1001 times of 20,000 UAVs at once were 0.16 GB (and as much again for |f|), held during the first block
    of a run that records only a few UAVs; the chunks hold at most SCALE_CHUNK_VALUES values, and give the
    maximum the whole sampling gives."""
    from wingwatch.roundoff import SCALE_CHUNK_VALUES, largest_fault, scale_times

    faults = _CountingFaults(20_000)
    times = scale_times(faults, 4.0)
    whole = float(np.abs(np.sin(times)[:, None] * np.arange(20_000)).max())
    assert whole == 19_999.0  # pi / 2, an event, is sampled
    assert largest_fault(faults, 4.0, 20_000) == whole
    assert faults.most_times == SCALE_CHUNK_VALUES // 20_000 == 50
    few = _CountingFaults(4)
    assert largest_fault(few, 4.0, 4) == 3.0 and few.most_times == times.size == 1002  # one chunk


def test_a_non_finite_fault_value_in_any_chunk_gives_no_scale():
    """A NaN in a later chunk gives 0, as a NaN in one sampling did (Python's max would skip it)."""
    from wingwatch.roundoff import largest_fault, scale_times

    last = float(scale_times(_CountingFaults(1), 4.0)[-1])
    assert largest_fault(_CountingFaults(20_000, nan_at=last), 4.0, 20_000) == 0.0
    assert largest_fault(_CountingFaults(20_000), 4.0, 20_000) > 0.0
