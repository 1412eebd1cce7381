"""Fault and disturbance signals (wingwatch.signals) against hand-computed values and statistics."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from _doc_examples import run_example
from _error_system import mode_by_hand
from wingwatch.errors import ConfigurationError, ScenarioError
from wingwatch.estimator import IntermediateEstimator
from wingwatch.presets import paper_gains, paper_model
from wingwatch.signals import (ComponentDamage, DisturbanceModel, Exponential, FaultSchedule, FaultSignal, HeldUniform,
                               Ramp, Sinusoid, SteadyWind, Step, WindField, WindModel, component_rng)
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology


def blocks(times: np.ndarray, size: int):
    """Consecutive slices of ``times``, as the simulator hands them out."""
    return [times[k:k + size] for k in range(0, times.size, size)]


def held_values(signal: HeldUniform, times: np.ndarray, size: int) -> np.ndarray:
    return np.concatenate([signal.values(chunk) for chunk in blocks(times, size)])


# ---------------------------------------------------------------------------
# held uniform samples
# ---------------------------------------------------------------------------
def test_held_uniform_sample_statistics():
    """20 runs x 50 channels x 1000 samples of U(-2, 2): mean, variance, range and a KS test."""
    signal = HeldUniform([np.random.default_rng(k) for k in range(20)], 50, -2.0, 2.0, 0.1)
    samples = signal.values(np.arange(1000) * 0.1).reshape(-1)
    n, sigma = samples.size, 4.0 / np.sqrt(12.0)
    assert abs(samples.mean()) < 4 * sigma / np.sqrt(n)
    assert abs(samples.var() / sigma**2 - 1.0) < 4 * np.sqrt(0.8 / n)  # var of s^2/sigma^2 for U is 0.8/n
    assert -2.0 <= samples.min() < -1.99 and 1.99 < samples.max() <= 2.0
    assert scipy.stats.kstest(samples, scipy.stats.uniform(loc=-2.0, scale=4.0).cdf).pvalue > 1e-3


def test_held_uniform_is_constant_over_each_sample_period_and_changes_between():
    signal = HeldUniform([np.random.default_rng(5)], 3, -1.0, 1.0, 0.1)
    times = np.arange(1000) * 0.01
    values = held_values(signal, times, 37)
    by_sample = values.reshape(100, 10, 3)  # 10 steps of 0.01 s per 0.1 s sample
    assert np.all(by_sample == by_sample[:, :1])
    assert np.all(by_sample[1:, 0] != by_sample[:-1, 0])


def test_held_uniform_does_not_depend_on_dt_or_blocks():
    """dt = 0.01 and dt = 0.005, in blocks of any size, give the same held values at common times."""
    def make():
        return HeldUniform([component_rng(3, r, "damage") for r in (0, 4)], 2, -2.0, 2.0, 0.1)

    coarse = held_values(make(), np.arange(500) * 0.01, 13)
    fine = held_values(make(), np.arange(1000) * 0.005, 250)
    one_block = make().values(np.arange(500) * 0.01)
    assert np.array_equal(coarse, fine[::2])
    assert np.array_equal(coarse, one_block)


def test_held_uniform_is_each_runs_own_uniform_stream_across_refills():
    """Sample k of run r is the k-th row of Generator(r).uniform(low, high, (S, width)), past several refills."""
    samples, width = 3 * HeldUniform.MAX_DRAW_AHEAD + 17, 3
    signal = HeldUniform([np.random.default_rng(r) for r in range(5)], width, -2.0, 3.0, 0.1)
    values = held_values(signal, np.arange(samples * 10) * 0.01, 413)[::10]  # one step per sample
    expected = np.stack([np.random.default_rng(r).uniform(-2.0, 3.0, size=(samples, width)) for r in range(5)], axis=1)
    assert np.array_equal(values, expected)


def test_held_uniform_refuses_to_go_back_in_time():
    signal = HeldUniform([np.random.default_rng(0)], 1, 0.0, 1.0, 0.1)
    signal.values(np.array([1.0, 1.1]))
    with pytest.raises(ScenarioError, match="backwards"):
        signal.values(np.array([0.5]))


# ---------------------------------------------------------------------------
# wind (eqs. 23-26) and damage (eq. 31)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("form, expected", [
    # t:            0    5    17.5       30   215         400   401
    ("continuous", [0.0, 0.0, 0.5, 1.0, 0.5, 0.0, 0.0]),
    ("literal", [0.0, 0.0, 0.5, 1.0, -0.5, -1.0, 0.0]),
])
def test_wind_ramp_eq_24(form, expected):
    """V_a for t0 = 5, t1 = 30, t2 = 400 (Table 2) in units of V_smax.

    Up: (17.5 - 5) / (30 - 5) = 1/2. Down at t = 215, the middle of (30, 400]:
    continuous (215 - 400) / (30 - 400) = 1/2, literal (215 - 30) / (30 - 400) = -1/2;
    at t2 the literal form ends at -V_smax, the continuous one at 0.
    """
    wind = WindModel(ramp_form=form)
    t = np.array([0.0, 5.0, 17.5, 30.0, 215.0, 400.0, 401.0])
    v_smax = -3.2
    ramp = wind.ramp(t, np.array([[v_smax]]))[:, 0, 0]
    np.testing.assert_allclose(ramp, v_smax * np.array(expected), rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("gust_form", ["additive", "phase"])
def test_wind_speed_eqs_23_to_26_by_hand(gust_form):
    """d_w = V_const + V_a(t) + V_dmax rand(-1, 1) sin(2 pi t) + U(-pi, pi) (additive, as printed),
    or V_dmax rand(-1, 1) sin(2 pi t + U(-pi, pi)) (phase), from the documented random streams."""
    seed, run, period = 11, 2, 0.1
    wind = WindModel(gust_form=gust_form, sample_period=period)
    model = DisturbanceModel(1, wind=wind)
    model.reset(seed, np.array([run]), 4)
    t = np.arange(0, 40.0, 0.05)
    _, speed = model.values(t)

    params = component_rng(seed, run, "wind_parameters")
    v_const, v_smax, v_dmax = (params.uniform(*rng_range, size=1)[0] for rng_range in
                               (wind.constant_range, wind.static_max_range, wind.dynamic_max_range))
    sample = np.floor(t / period + 1e-9).astype(int)
    factor = component_rng(seed, run, "wind_gust_factor").uniform(-1, 1, size=sample[-1] + 1)[sample]
    uniform = component_rng(seed, run, "wind_gust_uniform").uniform(-np.pi, np.pi, size=sample[-1] + 1)[sample]
    ramp = np.where(t <= 5, 0.0, np.where(t <= 30, v_smax * (t - 5) / 25, v_smax * (t - 400) / (30 - 400)))
    if gust_form == "additive":
        gust = v_dmax * factor * np.sin(2 * np.pi * t) + uniform
    else:
        gust = v_dmax * factor * np.sin(2 * np.pi * t + uniform)
    expected = v_const + ramp + gust
    assert speed.shape == (t.size, 1, 4)
    np.testing.assert_allclose(speed[:, 0, :], expected[:, None] * np.ones(4), rtol=1e-12, atol=1e-12)


def test_damage_eq_31_envelope_and_per_uav_draws():
    """d_D = 0.5 e^(-3/t) rand[-2, 2], 0 at t = 0 (the limit), each UAV with its own draws."""
    seed, run = 4, 0
    model = DisturbanceModel(1, damage=ComponentDamage())
    model.reset(seed, np.array([run]), 3)
    t = np.array([0.0, 0.05, 0.5, 3.0, 30.0, 300.0])
    d, wind = model.values(t)
    assert wind is None
    noise = component_rng(seed, run, "damage").uniform(-2, 2, size=(3001, 3))
    sample = np.floor(t / 0.1 + 1e-9).astype(int)
    envelope = np.array([0.0] + [np.exp(-3.0 / tk) for tk in t[1:]])
    np.testing.assert_allclose(d[:, 0, :, 0], 0.5 * envelope[:, None] * noise[sample], rtol=1e-14, atol=0)
    assert d[0, 0, 0, 0] == 0.0 and np.all(np.isfinite(d))
    assert np.isclose(envelope[3], np.exp(-1.0))
    assert len(set(d[-1, 0, :, 0])) == 3


def test_disturbances_do_not_depend_on_dt():
    """Damage + wind at dt = 0.01 and dt = 0.005 agree at common times (held samples, same streams)."""
    def total(dt, block):
        model = DisturbanceModel(1, ComponentDamage(), WindModel(t0=1.0, t1=3.0, t2=6.0))
        model.reset(9, np.array([0, 1]), 4)
        times = np.arange(int(round(8.0 / dt))) * dt
        return np.concatenate([model.values(chunk)[0] for chunk in blocks(times, block)])

    coarse, fine = total(0.01, 64), total(0.005, 100)
    np.testing.assert_allclose(coarse, fine[::2], rtol=0, atol=1e-12)
    assert np.ptp(coarse) > 1.0


# ---------------------------------------------------------------------------
# deterministic faults (Table 1)
# ---------------------------------------------------------------------------
def test_fault_signals_by_hand():
    t = np.array([0.0, 9.99, 10.0, 20.0, 25.0])
    np.testing.assert_array_equal(Step(2.0, onset=10.0).value(t), [0, 0, 2, 2, 2])
    absolute = Exponential(-2.0, 0.2, onset=20.0).value(t)
    np.testing.assert_allclose(absolute, [0, 0, 0, -2 * np.exp(-4.0), -2 * np.exp(-5.0)], rtol=1e-15)
    from_onset = Exponential(-2.0, 0.2, onset=20.0, time_origin="onset").value(t)
    np.testing.assert_allclose(from_onset, [0, 0, 0, -2.0, -2 * np.exp(-1.0)], rtol=1e-15)
    cosine = Sinusoid(0.5, 1.0, onset=20.0)
    np.testing.assert_allclose(cosine.value(t), [0, 0, 0, 0.5 * np.cos(20.0), 0.5 * np.cos(25.0)], rtol=1e-15)
    shifted = Sinusoid(0.5, 1.0, onset=20.0, time_origin="onset")
    np.testing.assert_allclose(shifted.value(t), [0, 0, 0, 0.5, 0.5 * np.cos(5.0)], rtol=1e-15)
    for signal in (Exponential, Sinusoid):  # both say what t_ref is for each time_origin (Sinusoid left it undefined)
        assert "t_ref = 0" in signal.__doc__ and "t_ref = onset" in signal.__doc__, signal.__name__


def test_ramp_by_hand_rising_falling_and_saturated():
    t = np.array([0.0, 1.99, 2.0, 3.0, 5.0, 6.0, 10.0])
    rising = Ramp(0.5, onset=2.0)
    np.testing.assert_allclose(rising.value(t), [0, 0, 0, 0.5, 1.5, 2.0, 4.0], rtol=1e-15)
    # falling at -2 per s from 2 s, held at -3 from 2 + 3 / 2 = 3.5 s on
    falling = Ramp(-2.0, onset=2.0, limit=-3.0)
    np.testing.assert_allclose(falling.value(t), [0, 0, 0, -2.0, -3.0, -3.0, -3.0], rtol=1e-15)
    assert rising.event_times() == [2.0] and falling.event_times() == [2.0, 3.5]
    schedule = FaultSchedule(2, 1, {0: [(0, falling)], 1: [(0, Step(1.0, onset=1.0))]})
    assert schedule.event_times() == [1.0, 2.0, 3.5]


@pytest.mark.parametrize("build, message", [
    (lambda: Ramp(0.5, limit=-1.0), r"Ramp limit must be non-zero and of the sign of slope = 0\.5 .*got -1"),
    (lambda: Ramp(-0.5, limit=0.0), r"Ramp limit must be non-zero and of the sign of slope = -0\.5"),
    (lambda: Ramp(0.0, limit=1.0), r"Ramp limit 1 is never reached by a ramp of slope 0"),
    (lambda: Ramp(np.nan), "Ramp slope must be a finite number, got nan"),
    (lambda: Ramp(1.0, limit=np.inf), "Ramp limit must be a finite number, got inf"),
    (lambda: Ramp(1.0, onset=-1.0), "ramp onset must be a finite time >= 0 s"),
])
def test_bad_ramp_parameters_are_named(build, message):
    with pytest.raises(ScenarioError, match=message):
        build()


def test_ramp_fault_estimate_lags_by_the_error_systems_dc_gain_then_catches_up_at_the_limit():
    """The steady lag of the estimate behind a ramp f = s t is s G(0), G the error system's df/dt -> e_f.

    With w = [d; df/dt] = [0; s] constant, eq. 14 settles at e_f = G(0) s,
    G(0) = -Cf A_0^-1 E1[:, df/dt] for the mode lambda = 0 (the same ramp on
    every agent started at rest keeps zeta2 = 0, so only that mode is
    excited; A_0 is built by hand). The simulator holds f over each step: the
    staircase is the ramp delayed by dt / 2 plus a zero-mean sawtooth, so at
    the samples the lag is s (G(0) + dt / 2), the sawtooth adding a term of
    second order in dt (tolerance s dt^2). Once the ramp is held at its
    limit the fault is constant and the lag decays to 0. Transients have
    decayed by exp(-6.67 x 4) ~ 3e-12 at the times compared.
    """
    model, gains = paper_model(), paper_gains()
    A0, E1, Cf = mode_by_hand(model, gains, 0.0)
    G0 = float((-Cf @ np.linalg.solve(A0, E1[:, model.n_disturbances:]))[0, 0])
    slope, dt = 0.5, 0.002
    faults = FaultSchedule(4, 1, {i: [(0, Ramp(slope, onset=1.0, limit=3.0))] for i in range(4)})
    ds = Simulation(IntermediateEstimator(model, gains), Topology.paper_both_way(), faults, DisturbanceModel(1),
                    duration=12.0, dt=dt, record_dt=dt).run()
    lag = (ds.f - ds.f_hat).isel(fault=0)
    ramping = lag.sel(time=slice(5.0, 6.99)).values
    assert G0 > 10 * dt / 2  # the lag is the error system's, not the discretisation's
    np.testing.assert_allclose(ramping, slope * (G0 + dt / 2), rtol=0, atol=slope * dt**2)
    assert float(abs(lag.isel(time=-1)).max()) < 1e-9


def test_fault_schedule_sums_channels_and_reports_onsets():
    schedule = FaultSchedule(3, 2, {1: [(0, Step(1.0, onset=2.0)), (0, Step(0.5, onset=4.0))],
                                    2: [(1, Step(-1.0, onset=3.0))]})
    values = schedule.values(np.array([1.0, 3.0, 5.0]))
    np.testing.assert_array_equal(values[:, 1, 0], [0.0, 1.0, 1.5])
    np.testing.assert_array_equal(values[:, 2, 1], [0.0, -1.0, -1.0])
    assert np.count_nonzero(values) == 4
    np.testing.assert_array_equal(schedule.onsets(), [np.inf, 2.0, 3.0])
    np.testing.assert_array_equal(schedule.channel_onsets(), [[np.inf, np.inf], [2.0, np.inf], [np.inf, 3.0]])
    assert schedule.event_times() == [2.0, 3.0, 4.0]


@pytest.mark.parametrize("build, message", [
    (lambda: FaultSchedule(2, 1, {0: [(1, Step(1.0))]}), "channel 1"),
    (lambda: Step(1.0, onset=-1.0), "onset"),
    (lambda: Sinusoid(1.0, 1.0, time_origin="later"), "time_origin"),
    (lambda: WindModel(t0=10.0, t1=5.0), "t0"),
    (lambda: WindModel(constant_range=(2.0, -2.0)), "constant_range"),
    (lambda: DisturbanceModel(1, damage=ComponentDamage(channel=2)), "channel 2"),
    (lambda: component_rng(-1, 0, "damage"), "seed"),
    (lambda: HeldUniform([np.random.default_rng(0)], 1, 0.0, 1.0, 0.0), "period"),
])
def test_bad_signal_parameters_raise(build, message):
    with pytest.raises(ScenarioError, match=message):
        build()


@pytest.mark.parametrize("build, message", [
    (lambda: Step(np.nan), "Step amplitude must be a finite number, got nan"),
    (lambda: Exponential(1.0, np.inf), "Exponential rate_constant must be a finite number, got inf"),
    (lambda: Sinusoid(1.0, np.inf), "Sinusoid angular_frequency must be a finite number, got inf"),
    (lambda: Sinusoid(1.0, 1.0, phase=np.nan), "Sinusoid phase must be a finite number"),
    (lambda: ComponentDamage(scale=np.nan), "ComponentDamage scale must be a finite number, got nan"),
    (lambda: ComponentDamage(time_constant=-1.0), "ComponentDamage time_constant must be a finite number >= 0"),
    (lambda: ComponentDamage(low=2.0, high=-2.0), "ComponentDamage needs low <= high, got low=2.0, high=-2.0"),
    (lambda: ComponentDamage(sample_period=0.0), "ComponentDamage sample_period must be a finite number > 0"),
    (lambda: ComponentDamage(channel=0.5), "ComponentDamage channel must be an integer >= 0, got 0.5"),
    (lambda: WindModel(gust_frequency_hz=np.nan), "WindModel gust_frequency_hz must be a finite number > 0"),
    (lambda: WindModel(sample_period=-0.1), "WindModel sample_period must be a finite number > 0"),
    (lambda: WindModel(t2=np.inf), "WindModel t2 must be a finite number >= 0, got inf"),
    (lambda: WindModel(direction_deg=np.nan), "WindModel direction_deg must be a finite number"),
    (lambda: WindModel(dynamic_max_range=(-15.0, 0.0, 15.0)), "dynamic_max_range must be finite"),
    (lambda: FaultSchedule(2, 1, {0: [(0, Step(1.0)), (0, 1.5)]}),
     r"FaultSchedule faults\[0\]\[1\]: the signal must be a FaultSignal .*, got float 1.5"),
    (lambda: FaultSchedule(2, 1, {1: [Step(1.0)]}), r"faults\[1\]\[0\] must be a \(channel, signal\) pair, got Step"),
    (lambda: FaultSchedule(2, 1, {1: Step(1.0)}), r"faults\[1\] must be a list of \(channel, signal\) pairs"),
    (lambda: FaultSchedule(2, 1, {1: [(0.5, Step(1.0))]}), "fault on channel 0.5"),
])
def test_non_finite_or_out_of_range_signal_fields_are_named(build, message):
    with pytest.raises(ScenarioError, match=message):
        build()


@pytest.mark.parametrize("build, message", [
    (lambda: FaultSchedule(4, 1, None), r"FaultSchedule faults must be a dict of agent -> a list of \(channel, "
                                        r"signal\) pairs \(\{\} for none\), got NoneType None"),
    (lambda: FaultSchedule(4, 1, [(0, Step(1.0))]), r"FaultSchedule faults must be a dict .*, got list"),
    (lambda: FaultSchedule(4, 1, {}, None), r"FaultSchedule names must be a dict of agent -> a list of names"),
    (lambda: FaultSchedule(n_agents=-2, n_faults=1), r"FaultSchedule n_agents must be an integer >= 1, got -2"),
    (lambda: FaultSchedule(n_agents=0, n_faults=1), r"FaultSchedule n_agents must be an integer >= 1, got 0"),
    (lambda: FaultSchedule(n_agents=4.5, n_faults=1), r"FaultSchedule n_agents must be an integer >= 1, got 4\.5"),
    (lambda: FaultSchedule(n_agents=4, n_faults=-1), r"FaultSchedule n_faults must be an integer >= 0, got -1"),
    (lambda: FaultSchedule(n_agents=4, n_faults="1"), r"FaultSchedule n_faults must be an integer >= 0, got '1'"),
    (lambda: DisturbanceModel(-1), r"DisturbanceModel n_disturbances must be an integer >= 0, got -1"),
    (lambda: DisturbanceModel(1.5), r"DisturbanceModel n_disturbances must be an integer >= 0, got 1\.5"),
    (lambda: DisturbanceModel(1, damage=1.0), r"damage must be a ComponentDamage or None, got float 1\.0"),
    (lambda: DisturbanceModel(1, damage=WindModel()), r"damage must be a ComponentDamage or None, got WindModel"),
])
def test_a_schedule_s_or_disturbance_model_s_sizes_and_parts_are_checked_as_they_are_built(build, message):
    """Each failed later (an AttributeError of None.items or of float.channel) or was accepted (a negative size)."""
    with pytest.raises(ConfigurationError, match=message):
        build()
    assert FaultSchedule(np.int64(4), np.int64(1)).n_agents == 4  # numpy's integers are integers


def test_zero_damage_time_constant_is_a_constant_envelope():
    """time_constant = 0 (allowed by scenario files): d_D = scale rand for t > 0, still 0 at t = 0."""
    model = DisturbanceModel(1, damage=ComponentDamage(time_constant=0.0, low=1.0, high=1.0))
    model.reset(0, np.array([0]), 1)
    np.testing.assert_array_equal(model.values(np.array([0.0, 0.5, 2.0]))[0][:, 0, 0, 0], [0.0, 0.5, 0.5])


# a wind model of one's own ----------------------------------------------------
class _RandomGust(WindField):
    """d_w = a_r sin(t) per run, a_r uniform on [1, 2] from its own stream; a break at 2 s; no bound."""

    channel, direction_deg = 0, 90.0

    def draw(self, seed, run_indices, n_agents):
        amplitude = np.array([component_rng(seed, r, "wind_parameters").uniform(1.0, 2.0) for r in run_indices])
        return lambda times: (amplitude[None, :] * np.sin(times)[:, None])[..., None]

    def event_times(self):
        return [2.0]


def test_a_wind_field_of_ones_own_plugs_into_the_simulation():
    """Its speed is the disturbance's channel and the recorded wind speed, its break a block boundary, and a run
    draws the same wind alone as in a batch."""
    from wingwatch.presets import paper_estimator
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    sim = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1),
                     DisturbanceModel(1, wind=_RandomGust()), duration=4.0, dt=0.01, record_dt=0.1, seed=5)
    assert 2.0 in sim.event_times()
    batch = sim.run(runs=3)
    t = batch.time.values
    for r in range(3):
        amplitude = component_rng(5, r, "wind_parameters").uniform(1.0, 2.0)
        expected = amplitude * np.sin(t)[:, None] * np.ones(4)
        np.testing.assert_allclose(batch.d.values[r, :, :, 0], expected, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(batch.wind_speed.values[r], expected, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(sim.run(runs=[2]).d.values, batch.d.values[2])


def test_steady_wind_is_constant_and_bounds_itself():
    from wingwatch.health import disturbance_bound

    model = DisturbanceModel(2, damage=ComponentDamage(channel=1), wind=SteadyWind(-3.5, channel=0))
    model.reset(0, np.array([0, 1]), 4)
    d, wind = model.values(np.arange(0.0, 1.0, 0.01))
    assert (d[..., 0] == -3.5).all() and (wind == -3.5).all() and wind.shape == (100, 2, 4)
    assert disturbance_bound(DisturbanceModel(1, wind=SteadyWind(-3.5)), "peak") == 3.5
    assert SteadyWind().bound("rms") == 0.0  # calm air


@pytest.mark.parametrize("gust_form", ["additive", "phase"])
def test_the_wind_bounds_hold_for_the_drawn_wind_and_the_peak_bound_is_approached(gust_form):
    """WindModel.bound against a Monte Carlo of eq. 26 with Table 2's ranges, 2000 runs round the ramp's peak (t1 =
    30 s): no |d_w| above the peak bound, the largest within 15 % of it, and the RMS of all below the RMS bound.
    With the gust alone at V_dmax = 15 m/s the peak is reached within 3 % and the RMS is the statistical one,
    sqrt(15^2 / 6 + pi^2 / 3) (additive: below the bound, the sum of the parts' RMS) or 15 / sqrt(6) (phase: the
    bound itself): in the phase form U(-pi, pi) is the sine's phase and adds nothing to the speed."""
    times = np.arange(20.0, 40.0, 0.01)
    wind = WindModel(gust_form=gust_form)
    drawn = wind.draw(3, np.arange(2000), 1)(times)
    assert 0.85 * wind.bound("peak") < np.abs(drawn).max() <= wind.bound("peak")
    assert np.sqrt(np.mean(drawn ** 2)) <= wind.bound("rms")

    gust = WindModel(constant_range=(0.0, 0.0), static_max_range=(0.0, 0.0), dynamic_max_range=(15.0, 15.0),
                     gust_form=gust_form)
    drawn = gust.draw(3, np.arange(200), 1)(times)
    assert 0.97 * gust.bound("peak") < np.abs(drawn).max() <= gust.bound("peak")
    added = np.pi ** 2 / 3.0 if gust_form == "additive" else 0.0
    statistical = np.sqrt(15.0 ** 2 / 6.0 + added)
    assert np.sqrt(np.mean(drawn ** 2)) == pytest.approx(statistical, rel=0.01)
    assert statistical <= gust.bound("rms") + 1e-12
    if gust_form == "phase":
        assert gust.bound("rms") == pytest.approx(statistical, rel=1e-12)


def test_the_steady_wind_a_turn_meets_is_the_constant_and_the_ramp_without_the_gust():
    """max|V_const| + max|V_smax| max|V_a / V_smax| over [start, end]: the ramp of eq. 24 rises to V_smax at t1 = 30
    s and falls to 0 at t2 = 400 s (closed form); the literal form ends at -V_smax at t2. Against the speed drawn
    with the ranges' extremes and no gust, sampled over the interval; a SteadyWind is all steady, a wind of
    one's own gives none."""
    wind = WindModel()
    assert wind.steady_speed(200.0, 400.0) == pytest.approx(2.0 + 5.0 * 200.0 / 370.0, rel=1e-12)
    assert [wind.steady_speed(*span) for span in ((10.0, 50.0), (0.0, 4.0), (450.0, 500.0))] == [7.0, 2.0, 2.0]
    assert WindModel(ramp_form="literal").steady_speed(200.0, 500.0) == 7.0
    extreme = WindModel(constant_range=(2.0, 2.0), static_max_range=(5.0, 5.0), dynamic_max_range=(0.0, 0.0),
                        gust_form="phase")
    times = np.linspace(200.0, 400.0, 20001)
    drawn = extreme.draw(0, np.array([0, 1]), 4)(times)
    assert np.abs(drawn).max() == pytest.approx(extreme.steady_speed(200.0, 400.0), rel=1e-12)
    assert SteadyWind(-3.5).steady_speed(0.0, 1.0) == 3.5 and _RandomGust().steady_speed(0.0, 1.0) is None


def test_a_wind_field_is_checked_where_it_plugs_in():
    from wingwatch.health import disturbance_bound

    with pytest.raises(ScenarioError, match="wind must be a WindField .* got dict"):
        DisturbanceModel(1, wind={"speed": 3.0})
    with pytest.raises(ScenarioError, match="rms detection threshold needs a bound on the disturbance: _RandomGust "
                                            r"gives no rms bound on its wind speed: define _RandomGust.bound"):
        disturbance_bound(DisturbanceModel(1, wind=_RandomGust()), "rms")

    class Flat(_RandomGust):
        def draw(self, seed, run_indices, n_agents):
            return lambda times: np.zeros(times.size)

    model = DisturbanceModel(1, wind=Flat())
    model.reset(0, np.array([0, 1]), 4)
    with pytest.raises(ScenarioError, match=r"Flat: the wind speed of 3 times must have shape \(3, 2, 4\) or "
                                            r"\(3, 2, 1\) \(times, runs, UAVs\), got \(3,\)"):
        model.values(np.array([0.0, 0.1, 0.2]))
    with pytest.raises(ScenarioError, match="SteadyWind speed must be a finite number, got nan"):
        SteadyWind(np.nan)


def test_a_wind_fields_attributes_and_answers_are_checked_naming_it():
    """A float channel silently replaced the damage (assigned instead of added); bad returns failed in numba."""
    from wingwatch.health import disturbance_bound

    def gust(**attributes):
        return type("Gust", (_RandomGust,), attributes)()

    for attributes, message in [({"channel": 0.5}, r"Gust acts on disturbance channel 0.5; the model has 2 "
                                                   r"disturbance channels, numbered 0 to 1 \(a channel is an "
                                                   r"integer index\)"),
                                ({"channel": True}, "Gust acts on disturbance channel True"),
                                ({"direction_deg": np.nan}, "Gust.direction_deg must be a finite number of degrees")]:
        with pytest.raises(ScenarioError, match=message):
            DisturbanceModel(2, damage=ComponentDamage(), wind=gust(**attributes))
    with pytest.raises(ScenarioError, match="Gust.draw must return the wind speed as a function of time"):
        DisturbanceModel(1, wind=gust(draw=lambda self, *args: 3.0)).reset(0, np.array([0]), 4)
    listed = DisturbanceModel(1, wind=gust(draw=lambda self, seed, runs, n: lambda t: [[[1.0]]] * t.size))
    listed.reset(0, np.array([0]), 4)
    assert (listed.values(np.array([0.0, 0.1]))[0] == 1.0).all()  # a list of the right shape is read as numbers
    complex_wind = DisturbanceModel(1, wind=gust(draw=lambda self, seed, runs, n: lambda t: np.ones((t.size, 1, 1))
                                                 * 1j))
    complex_wind.reset(0, np.array([0]), 4)
    with pytest.raises(ScenarioError, match="Gust: the wind speed must be real numbers"):
        complex_wind.values(np.array([0.0]))
    with pytest.raises(ScenarioError, match=r"Gust.event_times must give finite times >= 0 s, got \[nan\]"):
        DisturbanceModel(1, wind=gust(event_times=lambda self: [np.nan])).event_times()
    for bound in (-0.5, np.inf, "3"):
        with pytest.raises(ScenarioError, match=r"Gust.bound\('rms'\) must be a finite number of m/s >= 0, got"):
            disturbance_bound(DisturbanceModel(1, wind=gust(bound=lambda self, method, b=bound: b)), "rms")


def test_a_plug_in_draws_from_streams_of_its_own_names():
    """Stable across calls, apart from each other and from the built-in components; a name is a string."""
    from wingwatch.signals import component_id

    own = component_rng(3, 2, "dryden_gust").random(4)
    np.testing.assert_array_equal(own, component_rng(3, 2, "dryden_gust").random(4))
    assert not np.array_equal(own, component_rng(3, 2, "gust_front").random(4))
    assert component_id("dryden_gust") > 2 ** 32 and component_id("damage") == 1
    with pytest.raises(ScenarioError, match="a random component is named by a non-empty string, got 7"):
        component_rng(3, 2, 7)


class _Wide(FaultSignal):
    """A user's fault signal whose shape() gives two values per time."""

    def __init__(self, onset=1.0) -> None:
        self.onset = onset

    def shape(self, t):
        return np.ones((np.size(t), 2))


def test_a_fault_signal_of_ones_own_is_checked_naming_it():
    """A wrong shape() was a bare numpy broadcast error, a NaN onset 'cannot convert float NaN to integer'."""
    with pytest.raises(ScenarioError, match=r"FaultSchedule faults\[1\]\[0\] \(_Wide\): its onset must be a finite "
                                            r"time >= 0 s, got nan"):
        FaultSchedule(4, 1, {1: [(0, _Wide(onset=np.nan))]})
    with pytest.raises(ScenarioError, match=r"FaultSchedule faults\[1\]\[0\] \(_Wide\): its value at 3 times failed"):
        FaultSchedule(4, 1, {1: [(0, _Wide())]}).values(np.array([0.0, 1.0, 2.0]))


class _Listed(FaultSignal):
    """A user's fault signal of 1 from its onset, whose event_times() are ``times``."""

    def __init__(self, times) -> None:
        self.onset, self.times = 1.0, times

    def shape(self, t):
        return np.ones_like(t)

    def event_times(self):
        return self.times


@pytest.mark.parametrize("times, shown", [([np.nan], r"\[nan\]"), ([2.0, -1.0], r"\[2\.0, -1\.0\]"),
                                          (3.0, r"3\.0"), ([np.inf], r"\[inf\]")])
def test_a_fault_signals_event_times_are_checked_naming_it(times, shown):
    """A NaN was a bare 'ValueError: cannot convert float NaN to integer' inside the simulator's time grid; a
    negative time was ignored. Faults are checked by the wind's checker, with the fault's place in the schedule."""
    faults = FaultSchedule(4, 1, {2: [(0, Step(1.0, onset=2.0)), (0, _Listed(times))]})
    with pytest.raises(ScenarioError, match=r"^FaultSchedule faults\[2\]\[1\]: _Listed.event_times must give "
                                            r"finite times >= 0 s, got " + shown + "$"):
        faults.event_times()
    assert FaultSchedule(4, 1, {2: [(0, _Listed([3.0, 1.5]))]}).event_times() == [1.5, 3.0]
    simulation = Simulation(IntermediateEstimator(paper_model(), paper_gains()), Topology.paper_both_way(), faults,
                            DisturbanceModel(1), duration=4.0)
    with pytest.raises(ScenarioError, match=r"^FaultSchedule faults\[2\]\[1\]: _Listed.event_times"):
        simulation.run()


def test_the_documented_intermittent_fault_needs_only_its_shape():
    """docs/failures.md's example: a FaultSignal had to write df/dt (shape_rate), which nothing read. f as recorded,
    against the pattern counted in steps of dt: on for 50 steps of every 200 from step 1000 (10 s) on."""
    example = run_example("failures.md", "A fault signal of your own")
    sim = Simulation(IntermediateEstimator(paper_model(), paper_gains()), Topology.paper_both_way(),
                     example["faults"], DisturbanceModel(1), duration=16.0, record_dt=0.01)
    ds = sim.run(variables=["f"])
    step = np.arange(1600)
    expected = np.where((step >= 1000) & ((step - 1000) % 200 < 50), 2.0, 0.0)
    np.testing.assert_array_equal(ds.f.sel(agent="F1", fault="f1").values, expected)
    assert not ds.f.sel(agent=["L", "F2", "F3"]).values.any()
    assert [(float(t), str(k)) for t, a, k in zip(ds.event_time.values, ds.event_agent.values, ds.event_kind.values)
            if a == "F1"] == [(10.0, "fault_onset")]


def test_a_schedule_refusing_a_signal_says_a_subclass_of_ones_own_is_accepted():
    with pytest.raises(ScenarioError, match=r"faults\[1\]\[0\]: the signal must be a FaultSignal \(Step, Exponential, "
                                            r"Sinusoid, Ramp, or from Python a subclass of your own\), got dict"):
        FaultSchedule(4, 1, {1: [(0, {"kind": "step"})]})


def test_a_nan_wind_is_named_as_the_winds():
    """It was blamed on DisturbanceModel.values, not the wind class the user wrote."""
    from wingwatch.errors import SimulationError
    from wingwatch.presets import paper_estimator
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    class NanGust(WindField):
        def draw(self, seed, run_indices, n_agents):
            return lambda t: np.where(t >= 1.0, np.nan, 0.0)[:, None, None] * np.ones((1, len(run_indices), 1))

    sim = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1),
                     DisturbanceModel(1, wind=NanGust()), duration=3.0)
    with pytest.raises(SimulationError, match=r"is NaN from t = 1 s, as DisturbanceModel.values \(its wind, "
                                              r"NanGust\) gives it"):
        sim.run()
