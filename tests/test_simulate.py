"""Verification of the simulator (wingwatch.simulate, wingwatch.kernels) against independent references.

References used: closed forms of the estimation error system (eq. 14) for
step and sinusoidal faults, the union of per-mode spectra, the analytical
step response of the plant, hand evaluation of eqs. 17-18, and
``scipy.signal.lsim`` of the stacked closed-loop system assembled from the
paper's equations in ``tests/stacked_reference.py``.
"""

from __future__ import annotations

import os
import re
import signal
import warnings

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment
from stacked_reference import scaled_gains, stacked_closed_loop, stacked_inputs

import wingwatch.simulate as simulate
from wingwatch.actuators import ActuatorFailure
from wingwatch.comms import CommunicationFailure
from wingwatch.errors import ScenarioError, SimulationError, SimulationInterrupted, TopologyError
from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator, UnstableEstimatorWarning
from wingwatch.inputs import ControlBlock, ControlSource, SignalInput
from wingwatch.presets import paper_estimator, paper_gains, paper_model
from wingwatch.scenario import BUILTIN_SCENARIOS, load_scenario
from _flight_helpers import parting_collisions
from wingwatch.signals import (ComponentDamage, DisturbanceModel, Exponential, FaultSchedule, FaultSignal, Sinusoid,
                               Step, WindModel)
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology

OUTPUT_VARIABLES = ("x", "x_hat", "f", "f_hat", "d", "u", "u_cmd", "y", "residual", "wind_speed")


def estimator(distributed_scale: float | None = None) -> IntermediateEstimator:
    gains = paper_gains() if distributed_scale is None else scaled_gains(distributed_scale)
    return IntermediateEstimator(paper_model(), gains)


def quiet(n_agents: int = 4) -> DisturbanceModel:
    return DisturbanceModel(1)


def full_simulation(**overrides) -> Simulation:
    """Every feature at once: faults, damage, wind with break points, an actuator failure, an input."""
    topology = Topology.paper_both_way()
    faults = FaultSchedule(4, 1, {0: [(0, Sinusoid(0.5, 1.0, onset=0.5))], 1: [(0, Step(2.0, onset=0.305))],
                                  3: [(0, Exponential(-2.0, 0.2, onset=1.0, time_origin="onset"))]})
    disturbances = DisturbanceModel(1, ComponentDamage(), WindModel(t0=0.5, t1=1.5, t2=2.5))
    settings = dict(estimator=estimator(0.1), topology=topology, faults=faults, disturbances=disturbances,
                    actuator_failures={2: [ActuatorFailure("lock_in_place", onset=1.2345)]},
                    control=SignalInput(lambda t: np.sin(2.0 * t)), duration=3.0, dt=0.01, record_dt=0.02,
                    seed=7)
    settings.update(overrides)
    return Simulation(**settings)


def assert_identical(a, b) -> None:
    for name in OUTPUT_VARIABLES:
        assert np.array_equal(a[name].values, b[name].values), name


# ---------------------------------------------------------------------------
# convergence with all disturbances off
# ---------------------------------------------------------------------------
def test_step_fault_estimate_converges_exactly():
    """A constant fault is estimated with zero steady-state error.

    After the onset df/dt = 0 and d = 0, so w = 0 in eq. 14 and xi = 0 is an
    equilibrium; the simulator keeps it one exactly (with zeta1 = 0 the held
    zeta2 is 0 too), so the error decays like exp(alpha t), alpha = spectral
    abscissa of the error system (about -6.67 1/s). 10 s after the onset the
    transient is below 2 exp(-66.7) ~ 1e-29; what is left is rounding of O(1)
    states over 2000 steps, far below the 1e-10 tolerance.
    """
    est, topology = estimator(), Topology.paper_both_way()
    alpha = ErrorSystem(est, topology).spectral_abscissa()
    onset, duration, amplitude = 10.0, 20.0, 2.0
    assert amplitude * np.exp(alpha * (duration - 0.01 - onset)) < 1e-20
    faults = FaultSchedule(4, 1, {1: [(0, Step(amplitude, onset=onset))]})
    ds = Simulation(est, topology, faults, quiet(), duration=duration, dt=0.01, record_dt=0.01).run()
    error = (ds.f - ds.f_hat).isel(fault=0)
    assert float(ds.f.sel(agent="F1").isel(time=-1, fault=0)) == amplitude
    assert float(abs(error.sel(agent="F1").sel(time=onset + 0.1, method="nearest"))) > 1e-2  # a real transient
    assert float(abs(error.isel(time=-1)).max()) < 1e-10
    assert float(abs(ds.residual.isel(time=-1)).max()) < 1e-10


def test_sinusoidal_fault_error_matches_frequency_response():
    """The same fault a cos(w t) on every agent gives e_f of the lambda = 0 mode.

    Identical agents started at rest have identical zeta1, so zeta2 =
    (L kron I) zeta1 = 0 exactly (rows of L sum to 0) and only the mode
    lambda = 0 of eq. 14 is excited: xi' = (A1 - rho1 Kb1 C1) xi + E1[:, d/dt f] df/dt.
    With df/dt = Re(j a w e^{jwt}) the steady state is
    e_f(t) = Re(G(jw) j a w e^{jwt}), G(s) = Cf (sI - A1 + rho1 Kb1 C1)^-1 E1[:, 1].

    The simulator holds f over each step: the staircase equals f(t - dt/2)
    up to O(dt^2), so at the samples e_f = f(t) - fhat(t) =
    e_pred(t - dt/2) + f'(t) dt/2 + O(dt^2). Compared in that form the
    residual is second order; the tolerance a w^2 dt^2 is the size of the
    staircase's second-order Taylor term (the first-order form would leave
    errors of a w dt / 2 = 2e-3, 5 % of the 0.047 amplitude).
    """
    model, gains = paper_model(), paper_gains()
    a, w, dt = 1.0, 2.0, 0.002
    S = gains.mu * model.F.T
    n, q = model.n_states, model.n_faults
    A1 = np.block([[model.A + model.F @ S, model.F], [-S @ (model.A + model.F @ S), -S @ model.F]])
    C1 = np.hstack([model.C, np.zeros((model.n_outputs, q))])
    Kbar1 = np.vstack([gains.K1, gains.K3])
    mode0 = A1 - gains.rho1 * Kbar1 @ C1
    fault_input = np.concatenate([np.zeros(n), np.ones(q)])  # E1 column of df/dt
    Cf = np.hstack([S, np.eye(q)])
    G = (Cf @ np.linalg.solve(1j * w * np.eye(n + q) - mode0, fault_input))[0]

    faults = FaultSchedule(4, 1, {i: [(0, Sinusoid(a, w))] for i in range(4)})
    ds = Simulation(IntermediateEstimator(model, gains), Topology.paper_both_way(), faults, quiet(),
                    duration=8.0, dt=dt, record_dt=dt).run()
    t = ds.time.values
    steady = t >= 4.0  # transient below exp(-6.67 * 4) ~ 3e-12
    error = (ds.f - ds.f_hat).values[steady, :, 0]
    predicted = np.real(G * 1j * a * w * np.exp(1j * w * (t[steady] - dt / 2)))
    staircase = -a * w * np.sin(w * t[steady]) * dt / 2
    assert abs(G) * a * w > 0.04
    np.testing.assert_allclose(error, (predicted + staircase)[:, None] * np.ones(4), rtol=0, atol=a * w**2 * dt**2)


# ---------------------------------------------------------------------------
# error system: stacked eigenvalues = union of mode poles
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("topology", [Topology.paper_both_way(), Topology.random_geometric_like(9, 4, seed=3)],
                         ids=["paper", "random"])
def test_stacked_error_system_spectrum_is_union_of_modes(topology):
    """eig(I kron M - L kron P) = union over eig(L) = lambda of eig(M - lambda P) (L symmetric)."""
    errors = ErrorSystem(estimator(0.3), topology)
    A_xi, _, _ = errors.stacked_matrices()
    stacked = np.linalg.eigvals(A_xi)
    modes = errors.mode_poles().reshape(-1)
    assert stacked.size == modes.size == topology.n_agents * 5
    distance = np.abs(stacked[:, None] - modes[None, :])
    rows, cols = linear_sum_assignment(distance)
    scale = np.linalg.norm(A_xi, 2)
    assert np.max(distance[rows, cols]) < 1e-8 * scale
    # the modes really differ, so the comparison is not between copies of one spectrum
    assert np.ptp(errors.mode_poles().real.min(axis=1)) > 10.0


# ---------------------------------------------------------------------------
# the whole simulator against scipy.signal.lsim of the stacked closed loop
# ---------------------------------------------------------------------------
def lsim_mismatch(distributed_scale: float, dt: float) -> tuple[float, float]:
    """Largest |simulator - lsim| over x, xhat, etahat, and the largest |state|.

    Inputs: u = sin(3 t) commanded, a loss of effectiveness on F2 from
    0.4 s (plant gets 0.3 u, estimator is told u), faults on L and F1,
    component damage (random, held over 0.1 s), distinct initial states.
    lsim receives the same held inputs, read back from the results.
    """
    model, topology = paper_model(), Topology.paper_both_way()
    gains = scaled_gains(distributed_scale)
    faults = FaultSchedule(4, 1, {0: [(0, Sinusoid(0.5, 1.0))], 1: [(0, Step(2.0, onset=0.5))]})
    x0 = np.random.default_rng(0).normal(size=(4, model.n_states))
    sim = Simulation(IntermediateEstimator(model, gains), topology, faults, DisturbanceModel(1, ComponentDamage()),
                     actuator_failures={2: [ActuatorFailure("loss_of_effectiveness", 0.4, effectiveness=0.3)]},
                     control=SignalInput(lambda t: np.sin(3.0 * t)), duration=2.0, dt=dt, record_dt=dt,
                     initial_state=x0, seed=3)
    ds = sim.run()
    reference = stacked_closed_loop(model, gains, topology.laplacian())
    inputs = stacked_inputs(ds.u.values, ds.u_cmd.values, ds.f.values, ds.d.values)
    z0 = np.concatenate([x0.reshape(-1), np.zeros(4 * (model.n_states + model.n_faults))])
    x, xhat, etahat = reference.split(reference.lsim(inputs, ds.time.values, z0))
    S = gains.mu * model.F.T
    etahat_sim = ds.f_hat.values - np.einsum("qn,kin->kiq", S, ds.x_hat.values)
    pairs = ((ds.x.values, x), (ds.x_hat.values, xhat), (etahat_sim, etahat))
    mismatch = max(np.max(np.abs(a - b)) for a, b in pairs)
    return mismatch, max(np.max(np.abs(b)) for _, b in pairs)


def test_matches_lsim_to_rounding_without_distributed_term():
    """With K2 = K4 = 0 every input is piecewise constant: ZOH is exact, and so is lsim(interp=False)."""
    mismatch, scale = lsim_mismatch(0.0, 0.01)
    assert mismatch < 1e-11 * scale


def test_matches_lsim_to_first_order_in_dt_with_held_zeta2():
    """With K2 C != 0 the simulator holds zeta2 over a step, lsim lets it act continuously.

    The local error per step is O(dt^2), so the global error is O(dt): it
    must halve with dt (ratio 2 within 10 %) and be small in absolute terms.
    """
    coarse, scale = lsim_mismatch(0.1, 0.004)
    fine, _ = lsim_mismatch(0.1, 0.002)
    assert coarse > 1e-6 * scale  # the held coupling really has an effect
    assert 1.8 < coarse / fine < 2.2
    assert fine < 1e-2 * scale


# ---------------------------------------------------------------------------
# reproducibility
# ---------------------------------------------------------------------------
def test_same_seed_is_bit_identical_and_seeds_differ():
    first, second = full_simulation().run(), full_simulation().run()
    assert_identical(first, second)
    other = full_simulation(seed=8).run()
    assert not np.array_equal(first.d.values, other.d.values)
    assert not np.array_equal(first.x.values, other.x.values)


def test_batch_equals_runs_simulated_separately():
    sim = full_simulation()
    batch = sim.run([0, 1, 2])
    assert batch.sizes["run"] == 3
    for r in range(3):
        single = sim.run(np.array([r]))
        assert_identical(batch.sel(run=r), single)
    assert not np.array_equal(batch.x.sel(run=0).values, batch.x.sel(run=1).values)


def test_trajectory_dims_are_run_time_agent_then_the_channel_of_result_channels():
    """The order RESULT_CHANNELS documents: run, time, agent, then the variable's channel (no run for one run)."""
    sim = full_simulation()
    batch, single = sim.run([0, 1]), sim.run(1)
    recorded = [name for name in simulate.RESULT_CHANNELS if name in batch]
    assert {"x", "f_hat", "wind_speed"} <= set(recorded)
    for name in recorded:
        channel = simulate.RESULT_CHANNELS[name]
        assert batch[name].dims == ("run", "time", "agent") + ((channel,) if channel else ()), name
        assert single[name].dims == batch[name].dims[1:], name


def test_results_do_not_depend_on_block_size(monkeypatch):
    reference = full_simulation().run([0, 1])
    monkeypatch.setattr(simulate, "BLOCK_ELEMENT_BUDGET", 300)  # blocks of a few steps
    assert_identical(full_simulation().run([0, 1]), reference)


@pytest.mark.parametrize("events, max_steps, cut_period", [
    ([], 1000, None), ([0.35, 1.0, 2.005], 7, None), ([0.9, 1.234], 50, 0.1), ([0.5], 3, 0.25)])
def test_blocks_cover_the_steps_in_order_with_consecutive_record_slots(events, max_steps, cut_period):
    """time_blocks: every output sample taken once, in order, and each block's samples consecutive (the
    recorder writes a block's samples to a slice), with events between grid points and blocks cut short."""
    dt, record_every, duration = 0.01, 3, 2.5
    blocks = list(simulate.time_blocks(duration, dt, record_every, events, max_steps, cut_period))
    slots = [block.record_slot[block.record_slot >= 0] for block in blocks]
    for block_slots in slots:
        if block_slots.size:
            np.testing.assert_array_equal(block_slots, block_slots[0] + np.arange(block_slots.size))
    np.testing.assert_array_equal(np.concatenate(slots), np.arange(int(np.ceil(round(duration / dt) / record_every))))
    starts = np.concatenate([block.times for block in blocks])
    assert np.all(np.diff(starts) > 0) and starts[0] == 0.0
    assert sum(block.times.size * block.dt for block in blocks) == pytest.approx(duration)


@pytest.mark.parametrize("marked", [[3, 13, 23], [0], [5, 6, 7], [1, 2, 4], [0, 10, 30]])
def test_recorded_steps_as_a_slice_select_the_same_rows(marked):
    """_as_slice: evenly spaced marks become a slice (a view), others stay a mask; both select the same rows."""
    mask = np.zeros(40, dtype=bool)
    mask[marked] = True
    values = np.arange(40 * 3.0).reshape(40, 3)
    rows = simulate._as_slice(mask)
    np.testing.assert_array_equal(values[rows], values[mask])
    evenly = len(set(np.diff(marked))) <= 1
    assert isinstance(rows, slice) == evenly


@pytest.mark.parametrize("variables", [["f", "f_hat", "d"], ["f_hat"], ["x", "u_cmd", "wind_speed"], []])
def test_recording_a_subset_of_variables_keeps_their_values(variables):
    """Only the named trajectories are kept, with the full run's values; f_hat without the state is computed
    block by block from the recorded estimator state, the same numbers as from the whole record."""
    sim = full_simulation()
    full, part = sim.run([0, 1]), sim.run([0, 1], variables=variables)
    assert {name for name in part.data_vars if name in simulate.RESULT_VARIABLES} == set(variables)
    for name in variables:
        np.testing.assert_array_equal(part[name].values, full[name].values)
    assert "fault_onset" in part and "event_time" in part


def test_unknown_result_variable_is_refused():
    with pytest.raises(ScenarioError, match="unknown result variable.*pos_x.*known: x, x_hat"):
        full_simulation().run(variables=["f", "pos_x"])


# ---------------------------------------------------------------------------
# events between grid points
# ---------------------------------------------------------------------------
def plant_step_response(model, amplitude: float, onset: float, t: np.ndarray) -> np.ndarray:
    """x(t) of x' = A x + F f from rest, f = amplitude for t >= onset: A^-1 (e^{A (t - onset)} - I) F a."""
    out = np.zeros((t.size, model.n_states))
    for k, tk in enumerate(t):
        if tk > onset:
            out[k] = np.linalg.solve(model.A, (scipy.linalg.expm(model.A * (tk - onset)) - np.eye(model.n_states))
                                     @ model.F[:, 0] * amplitude)
    return out


@pytest.mark.parametrize("onset, dt", [(10.005, 0.01), (0.9, 0.03)],
                         ids=["between-grid-points", "on-grid-to-rounding"])
def test_step_fault_applied_exactly_at_its_onset(onset, dt):
    """The plant state follows the analytical step response from the onset itself.

    The second case is an onset on the grid (0.9 = 30 x 0.03) whose grid time
    30 * 0.03 = 0.8999999999999999 is one rounding below it.
    """
    model = paper_model()
    faults = FaultSchedule(4, 1, {1: [(0, Step(2.0, onset=onset))]})
    duration = dt * (round(onset / dt) + 30)
    ds = Simulation(estimator(), Topology.paper_both_way(), faults, quiet(), duration=duration, dt=dt,
                    record_dt=dt).run()
    t = ds.time.values
    expected = plant_step_response(model, 2.0, onset, t)
    np.testing.assert_allclose(ds.x.sel(agent="F1").values, expected, rtol=0, atol=1e-12)
    assert np.max(np.abs(expected[-1])) > 0.1


def test_off_grid_onset_equals_run_with_onset_on_grid():
    """Onset 10.005 s at dt = 0.01 equals dt = 0.005 (onset on the grid) for the whole state.

    K2 = K4 = 0 so that the held zeta2 (the only dt-dependent part) plays no role.
    """
    faults = FaultSchedule(4, 1, {1: [(0, Step(2.0, onset=10.005))]})
    runs = [Simulation(estimator(0.0), Topology.paper_both_way(), faults, quiet(), duration=10.2, dt=dt,
                       record_dt=0.01).run() for dt in (0.01, 0.005)]
    for name in ("x", "x_hat", "f_hat", "residual"):
        np.testing.assert_allclose(runs[0][name].values, runs[1][name].values, rtol=0, atol=1e-11)
    assert float(abs(runs[0].f_hat.sel(agent="F1").isel(time=-1, fault=0))) > 0.1


# ---------------------------------------------------------------------------
# actuator failures (eqs. 17-18)
# ---------------------------------------------------------------------------
def test_actuator_failures_follow_eqs_17_18():
    """u = u_in + sigma(t - t_f) (ubar - u_in) for each failure kind, with u_in = 1 + sin t.

    The lock-in-place onset 1.005 s lies between grid points: the actuator
    freezes at u_in(1.005), the command at the onset itself.
    """
    dt = 0.01

    def command(t):
        return 1.0 + np.sin(t)

    failures = {0: [ActuatorFailure("lock_in_place", onset=1.005)],
                1: [ActuatorFailure("hard_over", onset=1.0, value=3.0)],
                2: [ActuatorFailure("floating", onset=2.0, value=0.0)],
                3: [ActuatorFailure("loss_of_effectiveness", onset=0.5, effectiveness=0.4)]}
    ds = Simulation(estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), quiet(), actuator_failures=failures,
                    control=SignalInput(command), duration=3.0, dt=dt, record_dt=dt).run()
    t = ds.time.values
    u_in = command(t)
    ubar = {0: np.full_like(t, command(1.005)), 1: np.full_like(t, 3.0), 2: np.zeros_like(t), 3: 0.4 * u_in}
    onsets = {0: 1.005, 1: 1.0, 2: 2.0, 3: 0.5}
    for agent in range(4):
        # a record at t holds the input over [t, t + dt); the failure acts from t_f on
        sigma = (t >= onsets[agent]).astype(float)
        expected = u_in + sigma * (ubar[agent] - u_in)
        np.testing.assert_allclose(ds.u.isel(agent=agent, input=0).values, expected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(ds.u_cmd.isel(agent=agent, input=0).values, u_in, rtol=0, atol=1e-15)
    assert float(ds.u.isel(agent=0, input=0).sel(time=1.0, method="nearest")) == command(1.0)


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------
def simple(**overrides) -> Simulation:
    settings = dict(estimator=estimator(), topology=Topology.paper_both_way(), faults=FaultSchedule(4, 1),
                    disturbances=quiet(), duration=1.0, dt=0.01, record_dt=0.1)
    settings.update(overrides)
    return Simulation(**settings)


@pytest.mark.parametrize("overrides, message", [
    (dict(initial_state=[0.0, np.nan, 0.0, 0.0]), "initial_state"),
    (dict(initial_state=np.zeros((3, 4))), "initial_state"),
    (dict(duration=1.005), "duration"),
    (dict(record_dt=0.015), "record_dt"),
    (dict(dt=-0.01), "dt"),
    (dict(faults=FaultSchedule(3, 1)), "fault schedule"),
])
def test_bad_settings_raise_scenario_error(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        simple(**overrides)


@pytest.mark.parametrize("initial_state, said", [
    ("abc", r"'abc' \(could not convert string to float"),
    ([[0.0, 0.0], [0.0]], r"\[\[0\.0, 0\.0\], \[0\.0\]\] \("),
    ([0.0, "x", 0.0, 0.0], r"\[0\.0, 'x', 0\.0, 0\.0\]"),
    (np.array([0.0, 1j, 0.0, 0.0]), r"array\(\[0\.\+0\.j, 0\.\+1\.j, .*\(a state is real: complex numbers"),
])
def test_an_initial_state_that_is_no_numbers_is_refused_naming_it(initial_state, said):
    """initial_state="abc" failed with numpy's bare 'could not convert string to float', naming no parameter; a
    complex one lost its imaginary part with a mere ComplexWarning."""
    with pytest.raises(ScenarioError, match=r"^initial_state must be numbers, of shape \(4,\) or \(4, 4\), got "
                                            + said):
        simple(initial_state=initial_state)


@pytest.mark.parametrize("progress", [5, "bar", [print]])
def test_a_progress_that_is_no_callable_is_refused_before_the_run(progress, monkeypatch):
    """run(progress=5) failed with "'int' object is not callable" after simulating the first block."""
    sim = simple()
    monkeypatch.setattr(simulate._BatchRun, "execute", lambda *args: pytest.fail("the run started"))
    with pytest.raises(ScenarioError, match=rf"^progress must be a callable progress\(fraction\) or None, got "
                                            rf"{type(progress).__name__} "):
        sim.run(progress=progress)


def test_fault_on_missing_agent_raises():
    with pytest.raises(ScenarioError, match="agent 7"):
        FaultSchedule(4, 1, {7: [(0, Step(1.0))]})


def test_actuator_failure_on_missing_agent_raises():
    with pytest.raises(ScenarioError, match="agent 9"):
        simple(actuator_failures={9: [ActuatorFailure("floating", onset=0.1)]}).run()


@pytest.mark.parametrize("settings, message", [
    (dict(channel=True), r"channel must be an integer >= 0 \(the input that fails, 0-based\), got True"),
    (dict(channel=0.5), r"channel must be an integer >= 0 \(the input that fails, 0-based\), got 0\.5"),
    (dict(onset=None), r"onset must be a time >= 0 s, got None"),
    (dict(onset="1"), r"onset must be a time >= 0 s, got '1'"),
    (dict(kind="hard_over", value="x"), r"value must be a finite number, got 'x'"),
    (dict(kind="loss_of_effectiveness", effectiveness="0.5"), r"effectiveness < 1, got '0\.5'"),
])
def test_an_actuator_failure_setting_of_the_wrong_type_is_refused_naming_it(settings, message):
    """channel = True failed every input (numpy reads it as a mask); 0.5, None, "1" failed inside numpy."""
    with pytest.raises(ScenarioError, match=message):
        ActuatorFailure(**{"kind": "floating", "onset": 1.0, **settings})


def test_an_actuator_failure_under_an_agent_that_is_no_index_is_refused():
    with pytest.raises(ScenarioError, match=r"actuator_failures: unknown agent True \(a bool: an index is an integer, "
                                            r"a label a string\); agents are L, F1, F2, F3 \(indices 0\.\.3\)"):
        simple(actuator_failures={True: [ActuatorFailure("floating", onset=0.1)]})


def test_two_failures_of_one_input_are_refused_and_of_two_inputs_kept():
    """One lane holds one failure: a second on F1's input 0 would silently replace the first."""
    from wingwatch.inputs import SignalInput
    from wingwatch.presets import paper_model

    with pytest.raises(ScenarioError, match=r"agent 1 has 2 actuator failures of input 0 \(loss_of_effectiveness "
                                            r"from 3 s, hard_over from 8 s\): an input fails once in a run"):
        simple(actuator_failures={1: [ActuatorFailure("loss_of_effectiveness", 3.0, effectiveness=0.3),
                                      ActuatorFailure("hard_over", 8.0, value=5.0)]})
    model = paper_model()
    two_inputs = type(model)(model.A, np.hstack([model.B, model.B]), model.C, E=model.E, F=model.F)
    gains = paper_gains()
    sim = simple(estimator=IntermediateEstimator(two_inputs, gains), duration=2.0,
                 control=SignalInput(lambda t: np.ones((t.size, 2))),
                 actuator_failures={1: [ActuatorFailure("hard_over", 0.5, value=5.0, channel=0),
                                        ActuatorFailure("loss_of_effectiveness", 1.0, effectiveness=0.3, channel=1)]})
    u = sim.run().u.sel(agent="F1").values
    np.testing.assert_allclose(u[15], [5.0, 0.3])  # t = 1.5 s: both act


class _ShapedControl(ControlSource):
    """A user's control source whose inputs, all ones, have the shape ``shape(K, R, N, m)``."""

    uses_wind = False

    def __init__(self, shape) -> None:
        self.shape = shape

    def reset(self, n_runs, n_agents, n_inputs, actuators, rngs) -> None:
        self.sizes = (n_runs, n_agents, n_inputs)

    def advance(self, times, dt, wind_velocity, compensation=None, record=None) -> ControlBlock:
        u = np.ones(self.shape(times.size, *self.sizes))
        return ControlBlock(u, u)


class _ShapedDisturbance(DisturbanceModel):
    """A user's disturbance model whose d, all zeros, has the shape ``shape(K, R, N, r)``."""

    def __init__(self, shape) -> None:
        super().__init__(1)
        self.shape = shape

    def reset(self, seed, run_indices, n_agents) -> None:
        self.sizes = (len(run_indices), n_agents, self.n_disturbances)

    def values(self, times):
        return np.zeros(self.shape(times.size, *self.sizes)), None


@pytest.mark.parametrize("shape, got", [
    (lambda K, R, N, m: (K, R, N, m + 1), "(100, 1, 4, 2)"),  # a bare broadcast ValueError
    (lambda K, R, N, m: (K - 1, R, N, m), "(99, 1, 4, 1)"),  # a bare reshape ValueError in the kernel
    (lambda K, R, N, m: (K, R, N, m, 1), "(100, 1, 4, 1, 1)"),
    (lambda K, R, N, m: (K, R, N), "(100, 1, 4)"),
])
def test_a_control_source_s_inputs_of_the_wrong_shape_are_refused_naming_it_and_both_shapes(shape, got):
    """For m = 2, u of shape (K, R, N, 1) failed in the compiled kernel ("NameError: name 's15' is not defined")."""
    with pytest.raises(SimulationError, match=rf"^_ShapedControl\.advance returned ControlBlock\.u_cmd of shape "
                                              rf"{re.escape(got)}; expected \(K, R, N, m\) = \(100, 1, 4, 1\) "
                                              rf"\(K = 100 steps of the block, R = 1 run\(s\), N = 4 UAVs\)$"):
        simple(control=_ShapedControl(shape)).run()


def test_a_control_source_that_returns_no_control_block_is_refused_naming_it():
    class Tuple(_ShapedControl):
        def advance(self, *args, **kwargs):
            block = super().advance(*args, **kwargs)
            return block.u_cmd, block.u_applied

    with pytest.raises(SimulationError, match=r"^Tuple\.advance returned a tuple; expected a ControlBlock$"):
        simple(control=Tuple(lambda K, R, N, m: (K, R, N, m))).run()


@pytest.mark.parametrize("shape, got", [(lambda K, R, N, r: (K, R, N, r + 1), "(100, 1, 4, 2)"),
                                        (lambda K, R, N, r: (K, R, N + 1, r), "(100, 1, 5, 1)")])
def test_a_disturbance_model_s_values_of_the_wrong_shape_are_refused_naming_it_and_both_shapes(shape, got):
    with pytest.raises(SimulationError, match=rf"^_ShapedDisturbance\.values returned d of shape {re.escape(got)}; "
                                              rf"expected \(K, R, N, r\) = \(100, 1, 4, 1\)"):
        simple(disturbances=_ShapedDisturbance(shape)).run()


@pytest.mark.parametrize("signal, got", [(lambda t: np.ones((t.size, 3)), r"\(100, 3\)"),
                                         (lambda t: 1.0, r"\(\)")])
def test_a_signal_input_of_the_wrong_shape_is_refused_naming_both_shapes(signal, got):
    with pytest.raises(SimulationError, match=rf"^SignalInput signal returned shape {got} at 100 times; expected "
                                              r"\(K,\) or \(K, m\) = \(100,\) or \(100, 1\)"):
        simple(control=SignalInput(signal)).run()


def test_a_disconnected_topology_is_simulated_with_a_warning_naming_the_cut_off_agents():
    """F2 - F3 apart from L - F1: without the flight layer nothing needs the leader (the test below checks the
    estimates); the warning names them."""
    from wingwatch.topology import CutOffAtStartWarning

    with pytest.warns(CutOffAtStartWarning, match=r"^agents F2, F3 are not connected to the leader L"):
        simple(topology=Topology.from_edges(4, [(0, 1), (2, 3)]))


def test_pinning_gains_other_than_the_default_are_refused_as_not_simulated():
    """Eq. 10 runs on L alone: a pinned graph would give the unpinned estimates and record G as if it had acted."""
    line = Topology.family("line", 10)
    pinning = np.r_[1.0, np.full(9, 2.0)]
    with pytest.raises(TopologyError, match=r"^Topology.pinning gives F1 g = 2, F2 g = 2, .*F8 g = 2 and 1 more, "
                                            r"not the default g = e_0 .*pinning is not simulated, .*eigenvalues of L"):
        simple(topology=Topology(line.adjacency_sparse, pinning=pinning), faults=FaultSchedule(10, 1))
    with pytest.raises(TopologyError, match=r"^Topology.pinning gives L g = 0.5, not the default"):
        simple(topology=Topology(Topology.paper_both_way().adjacency_sparse, pinning=[0.5, 0, 0, 0]))
    default = Topology(Topology.paper_both_way().adjacency_sparse, pinning=[1.0, 0, 0, 0])
    assert simple(topology=default).topology is default  # the default, given explicitly, is simulated


def test_diverging_gains_raise_simulation_error():
    """Sign-flipped K1, K3 make the error system unstable (spectral abscissa about +94 1/s)."""
    g = paper_gains()
    bad = IntermediateEstimator(paper_model(), EstimatorGains(-g.K1, g.K2, -g.K3, g.K4, g.rho1, g.rho2, g.mu))
    assert ErrorSystem(bad, Topology.paper_both_way()).spectral_abscissa() > 50
    faults = FaultSchedule(4, 1, {1: [(0, Step(1.0, onset=0.1))]})
    with pytest.warns(UnstableEstimatorWarning, match=r"not Hurwitz on this graph \(spectral abscissa 9\d\.\d+ 1/s"):
        diverging = simple(estimator=bad, faults=faults, duration=20.0)  # said when built, before any run
    with pytest.raises(SimulationError, match="diverged"):
        diverging.run()
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableEstimatorWarning)
        simple(faults=faults, duration=20.0)  # the paper's gains: no warning


class _Growing(FaultSignal):
    """exp(50 (t - onset)) from the onset: overflows to infinity 709.78 / 50 = 14.2 s after it."""

    def __init__(self, onset: float) -> None:
        self.onset = onset

    def shape(self, t):
        with np.errstate(over="ignore"):
            return np.exp(50.0 * (t - self.onset))


def test_a_divergence_names_the_agent_that_overflowed_first_and_when():
    """A growing fault on F2 from 1 s: the state overflows on F2 at about 15.2 s; the block ends at 20 s and
    by then infinity has spread to every agent, the leader first in lane order."""
    faults = FaultSchedule(4, 1, {2: [(0, _Growing(onset=1.0))]})
    with pytest.raises(SimulationError, match=r"diverged \(non-finite state\) by t = 15\.[23] s in run 0, "
                                              r"agent F2, the first to overflow"):
        simple(faults=faults, duration=20.0).run()
    with pytest.raises(SimulationError, match=r"by t = 20 s in run 0, agent F2, the first to overflow"):
        simple(faults=faults, duration=20.0, record_dt=5.0).run()  # no record between 15 s and the block's end


class _Constant(FaultSignal):
    """``value`` from the onset on: a user's signal that gives NaN or infinity."""

    def __init__(self, value: float, onset: float) -> None:
        self.amount, self.onset = value, onset

    def shape(self, t):
        return np.full_like(t, self.amount)


class _NanDisturbance(DisturbanceModel):
    """A user's disturbance model: zero, and NaN on d1 of UAV F1 in the batch's second run from 0.3 s."""

    def __init__(self) -> None:
        super().__init__(1)

    def reset(self, seed, run_indices, n_agents) -> None:
        self.sizes = (len(run_indices), n_agents, 1)

    def values(self, times):
        d = np.zeros((times.size,) + self.sizes)
        d[times >= 0.3, 1, 1, 0] = np.nan
        return d, None


class _NanCommand(_ShapedControl):
    """A user's control source: one, and NaN for F3 from 0.7 s."""

    def __init__(self) -> None:
        super().__init__(lambda K, R, N, m: (K, R, N, m))

    def advance(self, times, dt, wind_velocity, compensation=None, record=None) -> ControlBlock:
        block = super().advance(times, dt, wind_velocity)
        block.u_cmd[times >= 0.7, :, 3] = np.nan
        return block


@pytest.mark.parametrize("settings, runs, message", [
    (dict(faults=FaultSchedule(4, 1, {2: [(0, _Constant(np.nan, onset=0.5))]})), 1,
     r"the fault f1 of UAV F2 in run 0 is NaN from t = 0\.5 s, as FaultSchedule faults\[2\]\[0\] \(_Constant\) "
     r"gives it"),
    (dict(disturbances=_NanDisturbance()), [0, 5],
     r"the disturbance d1 of UAV F1 in run 5 is NaN from t = 0\.3 s, as _NanDisturbance\.values gives it"),
    (dict(control=_NanCommand()), 1, r"the commanded input u1 of UAV F3 in run 0 is NaN from t = 0\.7 s, as "
                                     r"_NanCommand\.advance gives it"),
    (dict(control=_NanCommand(), estimator_input="applied"), 1,
     r"the applied input u1 of UAV F3 in run 0 is NaN from t = 0\.7 s, as _NanCommand\.advance gives it"),
])
def test_a_nan_input_is_named_with_its_source_uav_run_and_time_not_as_a_divergence(settings, runs, message):
    """A NaN fault on F2 was "the simulation diverged ... agent L, the first to overflow": the lane largest
    before the state turned non-finite means nothing for an injected NaN."""
    with pytest.raises(SimulationError, match=rf"^{message}: the state turned non-finite through this input, not by "
                                              r"a divergence; check that source$"):
        simple(estimator=estimator(0.1), **settings).run(runs)


def test_an_input_that_turns_infinite_is_a_divergence_led_by_its_uav():
    """An infinite fault on F3 from 0.5 s was said to overflow first on the leader."""
    faults = FaultSchedule(4, 1, {3: [(0, _Constant(np.inf, onset=0.5))]})
    with pytest.raises(SimulationError, match=r"^the simulation diverged \(non-finite state\) by t = 0\.6 s in run 0, "
                                              r"agent F3, the first to overflow; check the gains, the step dt and the "
                                              r"faults and inputs \(its fault f1 from FaultSchedule faults\[3\]\[0\] "
                                              r"\(_Constant\) reached inf at t = 0\.5 s\)$"):
        simple(estimator=estimator(0.1), faults=faults).run()


def test_a_divergence_keeps_what_was_simulated_before_it():
    """The error of a diverged run carries the records of the blocks before the one that overflowed."""
    faults = FaultSchedule(4, 1, {1: [(0, Step(0.5, onset=0.5))], 2: [(0, _Growing(onset=1.0))]})
    with pytest.raises(SimulationError, match="diverged") as raised:
        simple(faults=faults, duration=20.0).run()
    partial = raised.value.partial
    assert partial.until == pytest.approx(1.0) and "diverged" in partial.reason  # blocks end at the onsets
    ds = partial.dataset()
    assert ds.attrs["complete"] == 0 and ds.attrs["simulated_until"] == partial.until
    assert ds.time.values[-1] < partial.until and ds.time.size == 10
    assert np.isfinite(ds.x.values).all() and np.isfinite(ds.f_hat.values).all()


@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler (a test runner's worker may ignore SIGINT), restored afterwards."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def pressing_ctrl_c(at: float, times: int = 1):
    """A progress callback that sends this process SIGINT ``times`` times once the run is ``at`` done."""
    sent = []

    def progress(fraction: float) -> None:
        while fraction >= at and len(sent) < times:
            sent.append(fraction)
            os.kill(os.getpid(), signal.SIGINT)
    return progress


def test_ctrl_c_stops_at_the_end_of_a_block_with_what_was_simulated(python_sigint):
    """The interrupted run's records, health timeline and events are those of the uninterrupted run up to
    where it stopped; a second Ctrl-C is not deferred."""
    scenario = load_scenario("multi_fault").with_overrides(simulation={"duration": 60.0})
    whole = scenario.build().run()
    with pytest.raises(SimulationInterrupted) as raised:
        scenario.build().run(progress=pressing_ctrl_c(0.4))
    partial = raised.value.partial
    assert 0.4 * 60.0 <= partial.until < 60.0 and partial.reason.startswith("interrupted")
    ds = partial.dataset()
    n = ds.time.size
    assert ds.time.values[-1] < partial.until <= ds.time.values[-1] + scenario.simulation.record_dt + 1e-9
    for name in ("x", "f_hat", "pos_x", "slot_error_along"):
        np.testing.assert_array_equal(ds[name].values, whole[name].values[:n])
    health = whole.health_time.values <= partial.until
    np.testing.assert_array_equal(ds.health.values, whole.health.values[health])
    events = whole.event_time.values <= partial.until
    assert events.sum() < whole.event.size and list(ds.event_kind.values) == list(whole.event_kind.values[events])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(KeyboardInterrupt) as twice:
        scenario.build().run(progress=pressing_ctrl_c(0.4, times=2))
    assert not isinstance(twice.value, SimulationInterrupted)


def test_ctrl_c_is_not_deferred_under_another_handler(python_sigint):
    """A program with its own SIGINT handler keeps it: the run is not stopped by wingwatch."""
    heard = []
    signal.signal(signal.SIGINT, lambda *_: heard.append(1))
    faults = FaultSchedule(4, 1, {1: [(0, Step(0.5, onset=1.0))]})
    ds = simple(faults=faults, duration=3.0).run(progress=pressing_ctrl_c(0.2))
    assert heard == [1] and "complete" not in ds.attrs and ds.time.size == 30


def test_a_campaign_s_write_holds_every_ctrl_c_and_says_it_was_pressed(python_sigint):
    """hold_every_press (a batch's write): a second Ctrl-C is held too, and Python's handler is back after."""
    with simulate.deferred_interrupt(hold_every_press=True) as interrupted:
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)
        pressed = interrupted()
    assert pressed and signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ctrl_c_is_not_deferred_outside_the_main_thread(python_sigint):
    """No handler can be set in another thread (a campaign's worker threads): the block runs as it is."""
    import threading

    seen = []

    def deferring() -> None:
        with simulate.deferred_interrupt(hold_every_press=True) as interrupted:
            seen.append((interrupted(), signal.getsignal(signal.SIGINT)))

    thread = threading.Thread(target=deferring)
    thread.start()
    thread.join()
    assert seen == [(False, signal.default_int_handler)]


def test_zero_gains_are_marginal_not_hurwitz():
    """With K = 0 the error system keeps the model's pole at 0, computed within about 1e-13 1/s of it, on
    either side by the machine's rounding (-8e-14 on one, +5e-14 on another): marginal, so the estimates
    never converge. Rounding must not make it count as stable."""
    zero = IntermediateEstimator(paper_model(), EstimatorGains(np.zeros((4, 3)), np.zeros((4, 3)),
                                                               np.zeros((1, 3)), np.zeros((1, 3))))
    errors = ErrorSystem(zero, Topology.paper_both_way())
    assert abs(errors.spectral_abscissa()) < 1e-12 and not errors.is_hurwitz()
    with pytest.warns(UnstableEstimatorWarning, match="not below 0 by more than rounding"):
        simple(estimator=zero)


def _coupled_estimator():
    """The paper's gains with a distributed part K2 = K1 / 2, K4 = K3 / 2: eq. 14 is Hurwitz (the same
    abscissa as the paper's, -6.67 1/s), but the coupling is stiff enough that holding zeta2 over steps of
    20 ms destabilises the simulated estimator."""
    g = paper_gains()
    return IntermediateEstimator(paper_model(), EstimatorGains(g.K1, g.K1 / 2, g.K3, g.K3 / 2, g.rho1, g.rho2, g.mu))


def test_the_step_check_depends_on_the_graph_as_the_modes_do():
    """The step map's radius grows with the Laplacian eigenvalue: steps of 10 ms are stable on the paper's
    graph (largest eigenvalue 4) and unstable on the complete graph of 8 UAVs (8), so a reconfiguration
    that adds links can make the same step too long (the simulator checks every new graph)."""
    estimator = _coupled_estimator()
    assert simulate.step_too_long(ErrorSystem(estimator, Topology.paper_both_way()), 0.01) is None
    dense = Topology.from_edges(8, [(i, j) for i in range(8) for j in range(i + 1, 8)])
    reason = simulate.step_too_long(ErrorSystem(estimator, dense), 0.01)
    assert reason is not None and "dt = 0.01 s is too long" in reason


def test_sampled_mode_matrices_tend_to_the_mode_dynamics():
    """exp(dt x mode poles) are the eigenvalues of the step maps, to first order as dt -> 0."""
    errors = ErrorSystem(_coupled_estimator(), Topology.paper_both_way())
    dt = 1e-6
    steps = errors.sampled_mode_matrices(dt)
    assert len(steps) == len(errors.eigenvalues) == 4  # one step map per mode of the paper's 4-UAV graph
    for lam, step in zip(errors.eigenvalues, steps, strict=True):
        continuous = np.linalg.eigvals(errors.estimator.mode_matrix(lam))
        sampled = np.log(np.linalg.eigvals(step).astype(complex)) / dt
        distance = np.abs(continuous[:, None] - sampled[None, :])
        rows, columns = linear_sum_assignment(distance)
        assert distance[rows, columns].max() < 1e-4 * np.abs(continuous).max()


def test_a_step_too_long_for_the_gains_is_warned_of_and_its_radius_is_the_simulated_growth():
    """At dt = 20 ms the step maps have spectral radius 1.51: the simulated estimation error then grows by
    that factor per step (measured here over 49 steps of the kernel's own run), though eq. 14 is Hurwitz."""
    estimator = _coupled_estimator()
    errors = ErrorSystem(estimator, Topology.paper_both_way())
    assert errors.is_hurwitz() and errors.sampled_spectral_radius(0.01) < 1 < errors.sampled_spectral_radius(0.02)
    x0 = np.array([[1.0, 0.5, -0.3, 0.2], [0.0, 0.0, 0.0, 0.0], [0.2, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.1]])
    with pytest.warns(UnstableEstimatorWarning, match=r"dt = 0.02 s is too long.*spectral radius 1.51 .*"
                                                      r"steps up to about 0.013 s keep it stable"):
        too_long = simple(estimator=estimator, dt=0.02, record_dt=0.02, duration=2.0, initial_state=x0)
    ds = too_long.run()
    error = np.linalg.norm((ds.x_hat - ds.x).transpose("time", ...).values.reshape(ds.time.size, -1), axis=1)
    first, last = np.searchsorted(ds.time.values, [1.0, 1.98])
    growth = (error[last] / error[first]) ** (1 / (last - first))
    assert growth == pytest.approx(errors.sampled_spectral_radius(0.02), rel=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableEstimatorWarning)
        simple(estimator=estimator, dt=0.01, duration=2.0, initial_state=x0)


class _ForwardEulerStep(ErrorSystem):
    """A stand-in whose step map is forward Euler's on x' = -a x, radius |1 - a h|: stable exactly below h = 2 / a."""

    rate = 4.0

    def sampled_spectral_radius(self, dt: float) -> float:
        return abs(1.0 - self.rate * dt)


class _AlwaysContracting(_ForwardEulerStep):
    """The exact step map exp(-a h) of x' = -a x: stable at every step."""

    def sampled_spectral_radius(self, dt: float) -> float:
        return float(np.exp(-self.rate * dt))


@pytest.mark.parametrize("dt", [0.01, 0.3, 0.49, 1.0, 20.0])
def test_the_largest_stable_step_is_the_closed_form_boundary_from_a_stable_or_an_unstable_start(dt):
    """|1 - a h| < 1 for 0 < h < 2 / a = 0.5 s: the search finds 0.5 from below it (doubling up) and from above,
    to 2**-30 of the bracket it bisects (20 s at most here)."""
    euler = _ForwardEulerStep(paper_estimator(), eigenvalues=[0.0])
    assert euler.largest_stable_step(dt) == pytest.approx(2.0 / euler.rate, rel=1e-7)
    assert euler.largest_stable_step(dt) < 2.0 / euler.rate  # a stable step, not the unstable end


def test_a_step_map_stable_at_every_step_tried_gives_an_infinite_largest_step():
    always = _AlwaysContracting(paper_estimator(), eigenvalues=[0.0])
    assert always.largest_stable_step(0.1) == np.inf
    # the paper's printed gains on its graph stay stable up to 2**10 x 10 ms (docs/math.md: up to dt = 1 s)
    assert ErrorSystem(paper_estimator(), Topology.paper_both_way()).largest_stable_step(0.01) == np.inf


def test_the_largest_stable_step_from_a_stable_dt_is_the_one_the_build_time_warning_gives():
    """The coupled gains turn unstable between 10 and 20 ms: asked from 10 ms (stable) the search goes up to the
    same boundary as from 20 ms (the simulator's warning, which reports it to 3 digits), not 10 ms."""
    errors = ErrorSystem(_coupled_estimator(), Topology.paper_both_way())
    upward, downward = errors.largest_stable_step(0.01), errors.largest_stable_step(0.02)
    assert upward == pytest.approx(downward, rel=1e-8) and 0.0125 < upward < 0.0135
    assert errors.sampled_spectral_radius(upward) < 1 <= errors.sampled_spectral_radius(upward * (1 + 1e-6))
    with pytest.warns(UnstableEstimatorWarning) as caught:
        simple(estimator=_coupled_estimator(), dt=0.02, record_dt=0.02, duration=0.2)
    reported = re.search(r"steps up to about ([0-9.e-]+) s keep it stable", str(caught[0].message))
    assert float(reported.group(1)) == float(f"{upward:.3g}")


def test_a_follower_the_leader_does_not_reach_runs_its_own_estimator_and_only_a_flying_formation_refuses_it():
    """F3 hears no one (L -> F1 -> F2 <- F3, F2 -> F4): zeta2 (eq. 10) weighs what an agent hears by L alone, so F3's
    estimate is the decentralised estimator's (rho2 = 0) to the last bit, while F2, which hears F3, is coupled to
    it. The simulation warns and runs; the flight layer, whose slots need the leader's broadcast, refuses."""
    import dataclasses

    import networkx as nx

    from wingwatch.flight.config import FlightConfig
    from wingwatch.topology import CutOffAtStartWarning, CutOffWarning

    graph = Topology.from_networkx(nx.DiGraph([("L", "F1"), ("F1", "F2"), ("F3", "F2"), ("F2", "F4")]), leader="L")
    coupled = _coupled_estimator()
    faults = FaultSchedule(5, 1, {1: [(0, Step(0.5, onset=0.3))], 3: [(0, Step(1.0, onset=0.5))]})
    x0 = np.linspace(-0.2, 0.3, 20).reshape(5, 4)
    with pytest.warns(CutOffAtStartWarning, match=r"^agent F3 is not reachable from the leader L in the starting "
                                                  r"graph, and simulated so"):
        sim = Simulation(coupled, graph, faults, DisturbanceModel(1, damage=ComponentDamage()), duration=2.0,
                         initial_state=x0)
    assert issubclass(CutOffAtStartWarning, CutOffWarning) and sim.estimates_converge
    decentralised = IntermediateEstimator(coupled.model, dataclasses.replace(coupled.gains, rho2=0.0))
    with pytest.warns(CutOffAtStartWarning):
        alone = dataclasses.replace(sim, estimator=decentralised).run(variables=["f_hat"])
    ds = sim.run(variables=["f_hat"])
    np.testing.assert_array_equal(ds.f_hat.sel(agent="F3").values, alone.f_hat.sel(agent="F3").values)
    assert np.abs(ds.f_hat.sel(agent="F2") - alone.f_hat.sel(agent="F2")).max() > 1e-3
    with pytest.raises(TopologyError, match=r"^agent F3 is not reachable from the leader L: the flight layer flies "
                                            r"each follower to its slot in the leader's frame"):
        flight = FlightConfig(formation={"shape": "v"}).build(5)
        Simulation(coupled, graph, FaultSchedule(5, 1), quiet(), control=flight, duration=1.0)


@pytest.mark.parametrize("runs, message", [
    (2.7, "runs must be a positive integer"), (0, "runs must be a positive integer"), (True, "positive integer"),
    ("2", "positive integer"), ([0, 5, 5], r"run indices repeat: \[0, 5, 5\]"),
    ([-1, 2], "run indices must be a non-empty list of integers >= 0"), ([], "non-empty list"),
])
def test_bad_run_counts_and_indices_are_refused(runs, message):
    with pytest.raises(ScenarioError, match=message):
        simple(duration=1.0).run(runs)


@pytest.mark.parametrize("overrides, message", [
    (dict(topology="abc"), "Simulation topology must be a Topology, got str"),
    (dict(faults=None), "Simulation faults must be a FaultSchedule, got NoneType"),
    (dict(disturbances=None), "Simulation disturbances must be a DisturbanceModel"),
    (dict(control=object()), "Simulation control must be a ControlSource, got object"),
    (dict(supervisors=[object()]), "Simulation supervisors must be a list of Supervisor, got object"),
    (dict(communication=[object()]), "Simulation communication must be a list of CommunicationFailure"),
    (dict(gain_guard=object()), "Simulation gain_guard must be a GainGuard, got object"),
    (dict(actuator_failures=[1, 2]), "Simulation actuator_failures must be a dict, got list"),
    (dict(actuator_failures={1: [3]}), r"Simulation actuator_failures\[1\] must be a list of ActuatorFailure"),
    (dict(attrs=[1]), "Simulation attrs must be a dict, got list"),
    (dict(dt=True), "dt must be a positive number of seconds, got True"),
])
def test_pieces_of_the_wrong_kind_are_named(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        simple(**overrides)


@pytest.mark.parametrize("seed", [1.5, -1, 2 ** 63, True])
def test_bad_seeds_are_refused(seed):
    with pytest.raises(ScenarioError, match=r"seed must be an integer in 0 .. 2\*\*63 - 1"):
        simple(duration=1.0, seed=seed)


def test_a_simulation_runs_again_with_another_batch_size():
    """A Simulation object is reusable: a second run with more runs re-sizes every component."""
    from wingwatch.scenario import load_scenario

    sim = load_scenario("paper_wind").with_overrides(simulation={"duration": 2.0}).build()
    small = sim.run(2)
    large = sim.run(3)
    assert large.sizes["run"] == 3
    np.testing.assert_array_equal(small.f_hat.values, large.f_hat.isel(run=slice(0, 2)).values)


def test_every_compiled_kernel_releases_the_gil():
    """Threads beside a simulation (a dask worker's event loop, a progress display) run while its kernels do."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import wingwatch
    import wingwatch.kernels as kernels
    from wingwatch.scenario import load_scenario

    load_scenario("paper_wind").build().run()  # compiles (or loads) the generated stepper
    found = {f"stepper {n}": stepper for n, stepper in enumerate(kernels._STEPPERS.values())}
    for info in pkgutil.walk_packages(wingwatch.__path__, "wingwatch."):
        if info.name.endswith("__main__"):  # runs the command line
            continue
        module = importlib.import_module(info.name)
        found.update({f"{info.name}.{name}": value for name, value in vars(module).items()
                      if isinstance(value, CPUDispatcher) and value.__module__ == info.name})
    assert len(found) > 40 and any(name.startswith("stepper") for name in found)
    holding = sorted(name for name, kernel in found.items() if not kernel.targetoptions.get("nogil"))
    assert not holding, f"kernels that hold the GIL: {holding}"


def test_simulations_in_threads_equal_those_run_one_after_the_other():
    """With the GIL released, two threads simulate at once; each result is the one it gives alone, bit for bit."""
    from concurrent.futures import ThreadPoolExecutor

    from wingwatch.scenario import load_scenario

    scenarios = [load_scenario("paper_wind").with_overrides(simulation={"duration": 60.0}, seed=seed)
                 for seed in (3, 4)]
    alone = [scenario.build().run(np.arange(6)) for scenario in scenarios]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(lambda scenario: scenario.build().run(np.arange(6)), scenarios))
    for one, other in zip(alone, together):
        for name in ("x", "f_hat", "d", "pos_x"):
            if name in one:
                np.testing.assert_array_equal(other[name].values, one[name].values)
    assert not np.array_equal(alone[0]["f_hat"].values, alone[1]["f_hat"].values)  # two different simulations


def _run_events(ds, run):
    return sorted((float(t), str(a), str(k), str(d)) for t, r, a, k, d in
                  zip(ds.event_time.values, ds.event_run.values, ds.event_agent.values, ds.event_kind.values,
                      ds.event_detail.values) if r == run)


@pytest.mark.parametrize("name", sorted(BUILTIN_SCENARIOS))
def test_every_run_of_a_batch_is_the_run_simulated_alone(name):
    """Bit for bit, trajectories and events: what a campaign's batch size must not change (65 s covers the
    departure of comf_follower2 at 60 s and the faults of every scenario)."""
    scenario = load_scenario(name)
    scenario = scenario.with_overrides(simulation={"duration": min(65.0, scenario.simulation.duration)})
    sim = scenario.build()
    batch = sim.run(3)
    for run in range(3):
        alone = sim.run([run])
        for name_, variable in alone.data_vars.items():
            if "event" in variable.dims:
                continue
            in_batch = batch[name_].sel(run=run) if "run" in batch[name_].dims else batch[name_]
            np.testing.assert_array_equal(in_batch.values, variable.values, err_msg=f"{name_} of run {run}")
        assert _run_events(batch, run) == _run_events(alone, run)


def test_runs_whose_collisions_differ_are_in_a_batch_what_they_are_alone():
    sim = parting_collisions().build()
    batch = sim.run(4)
    departures = batch["departure_time"].values
    assert len({tuple(row) for row in departures}) > 1  # the runs' graphs do part
    for run in range(4):
        alone = sim.run([run])
        assert _run_events(batch, run) == _run_events(alone, run)
        np.testing.assert_array_equal(batch["f_hat"].sel(run=run).values, alone["f_hat"].values)


class _ExtraControl(_ShapedControl):
    """Declares an extra variable ``e`` (m) and returns ``extra(K, R, N)`` for it (None: leaves it out)."""

    extra_variables = {"e": "m"}

    def __init__(self, extra, listed: bool = False) -> None:
        super().__init__(lambda K, R, N, m: (K, R, N, m))
        self.extra, self.listed = extra, listed

    def advance(self, times, dt, wind_velocity, compensation=None, record=None) -> ControlBlock:
        block = super().advance(times, dt, wind_velocity, compensation, record)
        values = self.extra(times.size, *self.sizes[:2])
        u = block.u_cmd.tolist() if self.listed else block.u_cmd
        return ControlBlock(u, u, {} if values is None else {"e": values})


@pytest.mark.parametrize("source, message", [
    (_ExtraControl(lambda K, R, N: None), r"_ExtraControl.advance returned no ControlBlock.extra\['e'\], which "
                                          r"_ExtraControl.extra_variables declares"),  # recorded as zeros
    (_ExtraControl(lambda K, R, N: np.ones((K, R, N, 1))), r"ControlBlock.extra\['e'\] of shape \(100, 1, 4, 1\); "
                                                            r"expected \(K, R, N\) = \(100, 1, 4\)"),
    (_ExtraControl(lambda K, R, N: np.ones((K, R, N)), listed=True), r"ControlBlock.u_cmd as a list; expected a "
                                                                      r"numpy array"),
])
def test_a_control_sources_extras_and_arrays_are_checked(source, message):
    with pytest.raises(SimulationError, match=message):
        simple(control=source).run()
    assert (simple(control=_ExtraControl(lambda K, R, N: np.full((K, R, N), 2.0))).run().e == 2.0).all()


def test_variables_given_as_one_name_are_that_name():
    """variables="f_hat" was read letter by letter: "unknown result variable(s) _, h, a, t"."""
    ds = simple().run(variables="f_hat")
    assert "f_hat" in ds and "x" not in ds


def test_a_ctrl_c_during_the_last_block_leaves_the_run_complete(python_sigint):
    """The run had simulated everything, yet was reported interrupted with complete = 0."""
    ds = simple(duration=3.0).run(progress=pressing_ctrl_c(1.0))
    assert "complete" not in ds.attrs and ds.time.size == 30


@pytest.mark.parametrize("record_dt", [0.01, 0.1])
def test_record_times_are_the_floats_nearest_to_the_decimal_multiples_of_record_dt(record_dt):
    """The time coordinate was arange(n) * record_dt: record 3 of 0.1 s at 0.30000000000000004 s, which
    ``sel(time=0.3)`` did not find. Each record time is now k x 0.1 computed with exact fractions, then rounded."""
    from fractions import Fraction

    simulation = simple(duration=10.0, record_dt=record_dt)
    times = simulation.run().time.values
    exact = [float(Fraction(k) * Fraction(str(record_dt))) for k in range(times.size)]
    assert times.size == round(10.0 / record_dt) and times.tolist() == exact
    assert exact != (np.arange(times.size) * record_dt).tolist()  # the old grid differed: the test can fail
    assert simulation.last_record_time() == exact[-1]
    tick = Fraction(str(record_dt))
    assert all(float(Fraction(k) * tick) == times[k] for k in (3, 35))  # 3 x 0.1 and 35 x 0.01 missed before


@pytest.mark.parametrize("period, dt", [(0.1, 0.01), (0.3, 0.1), (0.07, 0.01), (0.5, 0.5), (1e-3, 1e-4)])
def test_supervisor_instant_times_are_the_floats_nearest_to_the_decimal_multiples(period, dt):
    """The block ends (sums of steps, as the simulator forms them) of instants k = 1 .. 10^6 become the float
    nearest to k times the period's decimal, computed with exact fractions."""
    from fractions import Fraction

    every = round(period / dt)
    k = np.concatenate([np.arange(1, 2000), np.random.default_rng(0).integers(2000, 10 ** 6, 200)])
    ends = (k * every - 1) * dt + dt  # the start of an instant's last step plus the step
    times = simulate._instant_times(ends, period)
    assert times.tolist() == [float(Fraction(int(j)) * Fraction(str(period))) for j in k]


@pytest.mark.parametrize("rho2, coupled", [(0.0, False), (0.5, True)])
def test_a_decentralised_estimator_s_fault_estimate_ignores_the_other_uavs_faults(rho2, coupled):
    """[estimator] rho2 = 0 (gains with K2 C != 0: 0.2 K1, 0.2 K3; health monitor on): F2's f_hat is the same
    whether F1 has its step fault or not; with rho2 = 0.5 the same gains couple the estimators and F1's fault
    shows in F2's estimate."""
    g = paper_gains()
    inline = {"gains": "inline", "K1": g.K1.tolist(), "K2": (0.2 * g.K1).tolist(), "K3": g.K3.tolist(),
              "K4": (0.2 * g.K3).tolist(), "rho1": 0.5, "rho2": rho2, "mu": 1.2}
    scenario = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 14.0}, estimator=inline, disturbances={"damage": {"enabled": False}},
        health={"enabled": True})
    faulty = scenario.with_overrides(faults=[{"agent": "F1", "kind": "step", "amplitude": 2.0, "onset": 10.0}])
    calm = scenario.with_overrides(faults=[])
    with_fault, without = (s.build().run(variables=("f_hat",)).f_hat.sel(agent="F2").values for s in (faulty, calm))
    leak = np.abs(with_fault - without).max()
    if coupled:
        assert leak > 1e-3
    else:
        assert leak == 0.0


def test_a_block_ends_at_the_decimal_multiple_of_dt_it_is_on_the_grid():
    """The end of a block of partial results (simulated_until) was the float sum of its last step's start and dt:
    40399.840000000004 where the message said 40399.84. Off the grid (a step cut at an event), the sum is kept."""
    from wingwatch.simulate import Block, _block_end

    steps = Block(np.arange(6) * 0.01, 0.01, np.full(6, -1))
    assert float(steps.times[-1] + steps.dt) != 0.06  # the sum is not the decimal: the test can fail
    assert _block_end(steps, 0.01) == 0.06
    cut = Block(np.array([1.005]), 0.003, np.array([-1]))
    assert _block_end(cut, 0.01) == 1.005 + 0.003


def test_a_simulation_prints_as_one_line_of_its_agents_time_grid_faults_and_weights():
    """Not its matrices: the counts of what it was given, its weights (eq. 30's rho1, rho2, mu) and its parts."""
    sim = simple(faults=FaultSchedule(4, 1, {1: [(0, Step(1.0, onset=0.2)), (0, Step(0.5, onset=0.4))],
                                             "F3": [(0, Step(1.0, onset=0.3))]}),
                 actuator_failures={2: [ActuatorFailure("floating", onset=0.5)]},
                 communication=[CommunicationFailure("F2", "receiver", 0.2, 0.4)])
    assert repr(sim) == ("Simulation(4 agents L, F1, F2, F3; 1 s, dt = 0.01 s, recorded every 0.1 s; 3 faults, "
                         "1 actuator failure, 1 radio failure; rho1 = 0.5, rho2 = 0.5, mu = 1.2; control ZeroInput; "
                         "supervisors none)")
    large = simple(topology=Topology.family("ring", 500), faults=FaultSchedule(500, 1))
    assert "\n" not in repr(large) and len(repr(large)) < 300 and repr(large).startswith("Simulation(500 agents L, ")


def _degenerate_gain_warnings(estimator) -> list[str]:
    """The DegenerateGainWarnings a 1 s simulation of ``estimator`` on the paper's graph raises when built."""
    from wingwatch.estimator import DegenerateGainWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Simulation(estimator, Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1), duration=1.0)
    return [str(w.message) for w in caught if w.category is DegenerateGainWarning]


def test_degenerate_gains_are_warned_of_once_when_the_simulation_is_built_but_not_the_paper_s_printed_ones():
    """docs/math.md: wingwatch flags a gain term that does nothing. [K2; K4] C of the printed gains is 0 to their
    digits (the paper's distributed term is inactive, its own design): no warning in a run of them, as
    ``wingwatch check`` states it. Twice the printed K2, K4 (each row still a multiple of the left null vector
    [1, -2, 4] of C) and all-zero K1, K3 are warned of, one warning per inactive term."""
    import dataclasses

    model, printed = paper_model(), paper_gains()
    np.testing.assert_allclose(np.array([1.0, -2.0, 4.0]) @ model.C, 0.0, atol=1e-12)  # the left null vector
    assert not IntermediateEstimator(model, printed).couples_estimators
    assert _degenerate_gain_warnings(IntermediateEstimator(model, printed)) == []
    doubled = IntermediateEstimator(model, dataclasses.replace(printed, K2=2 * printed.K2, K4=2 * printed.K4))
    told = _degenerate_gain_warnings(doubled)
    assert len(told) == 1 and told == list(doubled.warnings_)
    assert told[0].startswith("the distributed output-error term is inactive: [K2, K4] C = 0 to rounding")
    zero = IntermediateEstimator(model, dataclasses.replace(printed, K1=0 * printed.K1, K3=0 * printed.K3))
    assert _degenerate_gain_warnings(zero) == [
        "the centralized output-error term is inactive: its gains [K1, K3] are all zero, so this term has no effect "
        "on the estimates; give nonzero gains (wingwatch design computes them)", *doubled.warnings_]
