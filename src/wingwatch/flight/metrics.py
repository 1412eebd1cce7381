"""Formation-flight metrics computed from a results Dataset.

All metrics use the recorded samples (period ``record_dt``), so times are
resolved to one sample and the closest approach is an upper bound on the
continuous-time minimum (two UAVs approaching at closing speed c can be up to
c record_dt / 2 closer between samples).

Definitions (e(t) = |e_F(t)| is the slot error of eq. 1, generalised to the
slot offset; for the leader, its distance from its path's reference point):

- slot-error RMSE: sqrt(mean over all samples of e(t)^2), m; also over the
  samples after the settling time (``slot_rmse_settled_m``);
- settling time: the first sample time t_s such that e(t) <= tolerance for
  every t >= t_s (0 if always inside), s; inf if it ends outside, or if it
  stays inside for less than ``settle_hold`` (5 s) before the record ends:
  the last moments of a run inside the band say nothing of settling, as the
  fault metrics' ``hold`` (wingwatch.metrics);
- peak control input: max |u(t)|, m/s^2, with u the PNG command (``u_cmd``
  when recorded, else ``u``), input channel 0;
- control convergence time: with u_inf the mean of u over the last
  ``final_window`` fraction of the record and delta(t) = |u(t) - u_inf|, the
  first sample time after which delta stays within the band
  max(``control_floor``, ``control_tolerance`` * max_t delta(t)): the
  settling time of the control input to its final level (5 % band by
  default, like a step-response settling time), held for ``settle_hold``
  as the settling time is. Sustained gusts keep delta above the band, and
  the convergence time is then inf;
- closest approach: min over samples and pairs of the distance between two
  UAVs, with the pair and the time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from wingwatch.errors import ScenarioError
from wingwatch.formatting import and_listed
from wingwatch.flight.formation import nearest_neighbours
from wingwatch.results import FORMATION_AGENT_DIM

__all__ = ["flight_metrics", "settling_time", "closest_approach", "PAPER_CONTROL_FIGURES",
           "paper_control_comparison", "paper_control_rows", "require_flight_variables", "wind_to_track"]

#: The paper's control-input figures (Section 3, Figs. 17-18), in words and numbers.
PAPER_CONTROL_FIGURES = {
    "peak_no_wind": ("below 7 m/s^2", 7.0),
    "peak_wind": ("above 12 m/s^2", 12.0),
    "convergence_wind": ("nearly 150 s", 150.0),
}


def settling_time(times: np.ndarray, values: np.ndarray, band: np.ndarray | float, hold: float = 0.0
                  ) -> np.ndarray:
    """First time after which ``values`` (T, ...) stay within ``band`` to the end; 0 if always, inf if never.

    ``times`` (T,) in s. A settling that lasts less than ``hold`` seconds
    before the end is no settling: inf. NaN values are no record (a UAV
    that has left its slot): a lane's end is its last finite value, and a
    lane without one never settles.

    >>> settling_time(np.arange(5.0), np.array([5.0, 3.0, 0.5, 2.0, 0.1]), 1.0)
    array(4.)
    >>> settling_time(np.arange(5.0), np.array([5.0, 3.0, 0.5, 2.0, 0.1]), 1.0, hold=1.0)
    array(inf)
    >>> settling_time(np.arange(5.0), np.array([5.0, 0.5, 0.1, np.nan, np.nan]), 1.0, hold=1.0)
    array(1.)
    """
    n_times = values.shape[0]
    recorded = np.isfinite(values)
    end = n_times - 1 - np.argmax(recorded[::-1], axis=0)  # each lane's last record
    outside = np.abs(np.where(recorded, values, 0.0)) > band
    first_inside = np.where(outside.any(axis=0), n_times - np.argmax(outside[::-1], axis=0), 0)
    settles = recorded.any(axis=0) & (first_inside <= end)
    settled = times[np.minimum(first_inside, n_times - 1)]
    held = times[end] - settled >= hold - 1e-9 * max(1.0, abs(float(times[-1])))  # (1e-9: the grid's rounding)
    return np.where(settles & held, settled, np.inf)


def closest_approach(pos_x: np.ndarray, pos_y: np.ndarray) -> tuple[float, int, int, int]:
    """Smallest distance between two UAVs over all samples of (T, N) positions.

    Returns (distance in m, sample index, agent a, agent b); brute force in
    time chunks for small N, a k-d tree per sample for large N.
    """
    n_times, n_agents = pos_x.shape
    if n_agents < 2:
        return math.inf, 0, 0, 0
    if n_agents <= 200:
        best = (math.inf, 0, 0, 0)
        chunk = max(1, 2_000_000 // (n_agents * n_agents))
        upper = np.triu(np.ones((n_agents, n_agents), dtype=bool), 1)
        for start in range(0, n_times, chunk):
            dx = pos_x[start:start + chunk, :, None] - pos_x[start:start + chunk, None, :]
            dy = pos_y[start:start + chunk, :, None] - pos_y[start:start + chunk, None, :]
            dist = np.where(upper, np.hypot(dx, dy), np.inf)
            k, a, b = np.unravel_index(np.argmin(dist), dist.shape)
            if dist[k, a, b] < best[0]:
                best = (float(dist[k, a, b]), int(start + k), int(a), int(b))
        return best
    best = (math.inf, 0, 0, 0)
    for k in range(n_times):
        dist, index = nearest_neighbours(np.column_stack([pos_x[k], pos_y[k]]))
        a = int(np.argmin(dist))
        if dist[a] < best[0]:
            best = (float(dist[a]), k, *sorted((a, int(index[a]))))
    return best


def require_flight_variables(ds: xr.Dataset, names) -> None:
    """Raise a ScenarioError naming the variables of ``names`` that ``ds`` lacks and why: the run did not fly (how
    to fly), or flew without collision handling, or ``[simulation] record`` left them out.

    For the flight's metrics and figures, which read what only a formation flight records.
    """
    missing = [name for name in names if name not in ds]
    if not missing:
        return
    from wingwatch.flight.kernel import COLLISION_VARIABLES, EXTRA_VARIABLES  # numba's: figure processes lack it

    if not any(name in ds for name in EXTRA_VARIABLES):
        raise ScenarioError(f"the results have no flight variables {missing}; the run did not fly: set "
                            "control.source = 'flight' (a [flight] table alone does not fly the formation), "
                            "or [simulation] record left them out")
    collision = [name for name in missing if name in COLLISION_VARIABLES]
    reasons = [f"{collision} only a flight with collision handling records ([flight.collision])"] if collision else []
    unrecorded = [name for name in missing if name not in COLLISION_VARIABLES]
    reasons += [f"{unrecorded} [simulation] record left out"] if unrecorded else []
    raise ScenarioError(f"the results of this flight have no {' and no '.join(reasons)}")


def _commands(ds: xr.Dataset) -> np.ndarray:
    """(T, N) the PNG command of input channel 0 of one run: ``u_cmd`` when recorded, else ``u``."""
    control = ds["u_cmd"] if "u_cmd" in ds else ds["u"]
    control = control.isel(input=0) if "input" in control.dims else control
    return control.transpose("time", "agent").values


#: The flight-layer variables :func:`flight_metrics` reads (and ``u_cmd`` or ``u``).
FLIGHT_METRIC_VARIABLES = ("pos_x", "pos_y", "slot_error_x", "slot_error_y")


def flight_metrics(ds: xr.Dataset, settle_tolerance: float = 2.0, control_tolerance: float = 0.05,
                   control_floor: float = 0.1, final_window: float = 0.1, settle_hold: float = 5.0
                   ) -> dict[str, Any]:
    """Slot-error, control-effort and separation metrics of one run (or each run of a batch).

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``pos_x``, ``pos_y``, ``slot_error_x``, ``slot_error_y``
        (time, agent) and ``u_cmd`` or ``u`` (time, agent, input); a leading
        ``run`` dimension gives one entry per run under ``"runs"``.
    settle_tolerance : float
        Slot-error band for the settling time, m.
    control_tolerance, control_floor : float
        Relative and absolute (m/s^2) band of the control convergence time.
    final_window : float
        Fraction of the record (at its end) that defines the final control level.
    settle_hold : float
        How long (s) the slot error and the control input must stay within
        their bands before the record ends for the settling and convergence
        times to be finite (else inf): one last sample inside says nothing.

    Returns
    -------
    dict
        ``agents``: per agent name, ``slot_rmse_m``, ``slot_rmse_settled_m``,
        ``settling_time_s``, ``peak_control_mps2``, ``control_convergence_time_s``;
        ``closest_approach``: ``distance_m``, ``time_s``, ``pair``; and the
        formation-wide ``peak_control_mps2``, ``control_convergence_time_s``
        (largest over agents) and ``settling_time_s`` (largest over followers).
        The definitions are in the module docstring.

    Raises
    ------
    ScenarioError
        Results without the flight variables, or of some UAVs only (``[simulation] record_agents``).
    """
    require_flight_variables(ds, FLIGHT_METRIC_VARIABLES)
    if FORMATION_AGENT_DIM in ds.dims:
        raise ScenarioError(f"the flight metrics judge the formation as a whole (the separation of every pair of "
                            f"UAVs, the followers' settling), of whose {ds.sizes[FORMATION_AGENT_DIM]} UAVs these "
                            f"results record {ds.sizes['agent']} ([simulation] record_agents); record every UAV")
    if "u_cmd" not in ds and "u" not in ds:
        raise ScenarioError("the results have no control input (u_cmd or u)")
    if not (settle_tolerance > 0 and control_tolerance > 0 and control_floor >= 0 and 0 < final_window <= 1
            and 0 <= settle_hold < math.inf):
        raise ScenarioError("need settle_tolerance > 0 m, control_tolerance > 0, control_floor >= 0 m/s^2, "
                            "0 < final_window <= 1 and a finite settle_hold >= 0 s")
    if "run" in ds.dims:
        return {"runs": [flight_metrics(ds.isel(run=k), settle_tolerance, control_tolerance, control_floor,
                                        final_window, settle_hold) for k in range(ds.sizes["run"])]}
    times = ds["time"].values
    names = [str(name) for name in ds["agent"].values]
    error = np.hypot(ds["slot_error_x"].transpose("time", "agent").values,
                     ds["slot_error_y"].transpose("time", "agent").values)
    settle = settling_time(times, error, settle_tolerance, settle_hold)
    after = times[:, None] >= settle[None, :]
    # a UAV that left the formation has no slot (NaN slot error): its slot
    # metrics cover the time it was in the formation
    in_formation = np.isfinite(error)
    squared = np.where(in_formation, error ** 2, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rmse = np.sqrt(squared.sum(axis=0) / in_formation.sum(axis=0))
        kept = after & in_formation
        rmse_settled = np.sqrt(np.where(kept, squared, 0.0).sum(axis=0) / kept.sum(axis=0))
    u = _commands(ds)
    tail = times >= times[0] + (1.0 - final_window) * (times[-1] - times[0])
    deviation = np.abs(u - u[tail].mean(axis=0))
    band = np.maximum(control_floor, control_tolerance * deviation.max(axis=0))
    converge = settling_time(times, deviation, band, settle_hold)
    distance, k, a, b = closest_approach(ds["pos_x"].transpose("time", "agent").values,
                                         ds["pos_y"].transpose("time", "agent").values)
    agents = {name: {"slot_rmse_m": float(rmse[j]), "slot_rmse_settled_m": float(rmse_settled[j]),
                     "settling_time_s": float(settle[j]), "peak_control_mps2": float(np.abs(u[:, j]).max()),
                     "control_convergence_time_s": float(converge[j])} for j, name in enumerate(names)}
    return {
        "settle_tolerance_m": settle_tolerance,
        "settle_hold_s": settle_hold,
        "agents": agents,
        "settling_time_s": float(settle[1:].max()) if len(names) > 1 else float(settle[0]),
        "peak_control_mps2": float(np.abs(u).max()),
        "control_convergence_time_s": float(converge.max()),
        "closest_approach": {"distance_m": distance, "time_s": float(times[k]),
                             "pair": (names[a], names[b]) if len(names) > 1 else ()},
    }


def paper_control_comparison(no_wind: dict[str, Any], wind: dict[str, Any] | None = None) -> str:
    """Markdown table of the paper's control-input figures (Figs. 17-18) beside ours.

    ``no_wind`` and ``wind`` are :func:`flight_metrics` results of the two cases.
    """
    rows = ["| Quantity | Paper (Figs. 17-18) | wingwatch |", "|---|---|---|",
            f"| peak control input, no wind | {PAPER_CONTROL_FIGURES['peak_no_wind'][0]} | "
            f"{no_wind['peak_control_mps2']:.2f} m/s^2 |"]
    if wind is not None:
        rows += [f"| peak control input, with wind | {PAPER_CONTROL_FIGURES['peak_wind'][0]} | "
                 f"{wind['peak_control_mps2']:.2f} m/s^2 |",
                 f"| control convergence time, with wind | {PAPER_CONTROL_FIGURES['convergence_wind'][0]} | "
                 f"{wind['control_convergence_time_s']:.1f} s |"]
    return "\n".join(rows)


def paper_control_rows(no_wind: xr.Dataset, wind: xr.Dataset, wind_direction_deg: float | None = None,
                       leader_path=None) -> list:
    """Rows of ``comparison.md`` for the paper's control-input figures (Figs. 17-18), from two results.

    Parameters
    ----------
    no_wind, wind : xarray.Dataset
        One run of each paper case, flown (``control.source = "flight"``).
    wind_direction_deg : float, optional
        The direction the wind of ``wind`` blows toward (``direction_deg``),
        degrees from the x axis.
    leader_path : LeaderPathConfig, optional
        The leader's path of both cases (``[flight.leader_path]``). With the
        direction, the with-wind row says how the wind lies to the path and
        what that does to the commands on its straight leg
        (:func:`_wind_direction_remark`).

    Returns
    -------
    list of wingwatch.report.ComparisonRow
        Peak |u| without and with wind, the control convergence time with
        wind, and the closest approach.
    """
    from wingwatch.report import ComparisonRow

    calm, windy = flight_metrics(no_wind), flight_metrics(wind)
    if "runs" in calm or "runs" in windy:
        raise ScenarioError("paper_control_rows compares single runs; select one run of each batch")

    def worst(m: dict, key: str, unit: str) -> str:
        name = max(m["agents"], key=lambda a: m["agents"][a][key])
        return f"{m['agents'][name][key]:.3g} {unit} ({name})"

    hold = f"{windy['settle_hold_s']:g} s"
    definition = ("5 % settling time of u_cmd to its mean over the last 10 % of the record, the band held for at "
                  f"least {hold} before the record ends (docs/flight.md); largest over the UAVs")
    unsettled = _never_settled(windy)
    return [
        ComparisonRow("Peak control input, no wind (Fig. 17)", PAPER_CONTROL_FIGURES["peak_no_wind"][0],
                      worst(calm, 'peak_control_mps2', "m/s^2"), "max |u_cmd| over time and UAVs",
                      f"PNG lateral acceleration; {_peak_moment(no_wind)}, which depends on the start geometry and "
                      f"path the paper does not give; {FAULTS_LEAVE_U}"),
        ComparisonRow("Peak control input, with wind (Fig. 18)", PAPER_CONTROL_FIGURES["peak_wind"][0],
                      worst(windy, 'peak_control_mps2', "m/s^2"), "max |u_cmd| over time and UAVs",
                      _wind_direction_remark(no_wind, wind, wind_direction_deg, leader_path)),
        ComparisonRow("Control convergence time, with wind (Fig. 18)", PAPER_CONTROL_FIGURES["convergence_wind"][0],
                      f"never ({unsettled})" if unsettled else worst(windy, 'control_convergence_time_s', "s"),
                      definition,
                      (f"never: with the wind, the command of {_named(unsettled)} never stays within the band for "
                       f"{hold} or more to the end of the record, {GUST_NEVER_ENDS}; " if unsettled else "")
                      + "the paper's inputs settle within about 150 s"),
        ComparisonRow("Closest approach between two UAVs (ours only)", "not reported",
                      f"{calm['closest_approach']['distance_m']:.3g} m (no wind), "
                      f"{windy['closest_approach']['distance_m']:.3g} m (wind)",
                      "min over record samples and pairs", ""),
    ]


def _never_settled(m: dict) -> str:
    """The UAVs of the flight metrics ``m`` whose command never settles (an infinite convergence time): ``all
    UAVs`` when none settles, else their labels (``F1 and F3``); empty when every one settles."""
    never = [name for name, values in m["agents"].items() if math.isinf(values["control_convergence_time_s"])]
    if never and len(never) == len(m["agents"]):
        return "all UAVs"
    return and_listed(never) if never else ""


def _named(unsettled: str) -> str:
    """``every UAV`` for :func:`_never_settled`'s ``all UAVs``, else the labels it gives."""
    return "every UAV" if unsettled == "all UAVs" else unsettled


#: Why no control-input row moves with the faults of Table 1 as the paper's Figs. 17-18 do (docs/flight.md, section 6):
#: said once, in the first control row of comparison.md.
FAULTS_LEAVE_U = ("the paper's inputs react to the faults of Table 1 (\"leader and followers 1 and 3 need the PNG "
                  "controller to be acting more\"); here those faults enter eq. 3 through F only and never change u, "
                  "for the paper defines no path from the faulty states to the guidance (docs/flight.md, section 6)")

#: Why the commands with the paper's wind never settle: the gust of eq. 25 lasts the whole run (docs/flight.md, 12).
GUST_NEVER_ENDS = ("for eq. 25's gust, V_dmax rand(-1, 1) sin(2 pi t) + U(-pi, pi) with V_dmax drawn once for the "
                   "whole run, never dies out as eq. 24's ramp does at t2, and the commands answer it once the "
                   "headings turn across the wind (docs/flight.md, section 12)")


def _peak_moment(ds: xr.Dataset) -> str:
    """When the largest |u_cmd| of the run ``ds`` comes and whose it is: at the first record, the join transient,
    the first command of the UAVs toward the slots they start away from (the paper's followers: 24/13 m/s^2)."""
    times, u = ds["time"].values, np.abs(_commands(ds))
    k = int(np.argmax(u.max(axis=1)))
    names = [str(name) for name, value in zip(ds["agent"].values, u[k]) if value == u[k].max()]
    whose = and_listed(names) + ("" if len(names) == 1 else " alike")
    if k == 0:
        slots = "its slot" if len(names) == 1 else "their slots"
        return f"the peak is the join transient at t = {times[0]:.4g} s: the first command of {whose}, toward {slots}"
    return f"the peak comes at t = {times[k]:.4g} s ({whose})"


#: Within this angle (degrees) of the track a wind counts as along it, within it of 90 as across it.
ALONG_TRACK_DEG = 10.0


def wind_to_track(wind_direction_deg: float, heading_deg: float) -> str:
    """How a wind blowing toward ``wind_direction_deg`` lies to a track of heading ``heading_deg``, in words.

    The wind speed of eqs. 23-26 takes either sign (V_const, V_smax and the
    gusts are drawn from ranges about 0), so a wind along the track is a
    tail- or a headwind by turns: the angle is taken modulo 180 degrees.

    Examples
    --------
    >>> wind_to_track(0.0, 0.0), wind_to_track(90.0, 0.0), wind_to_track(185.0, 0.0), wind_to_track(135.0, 0.0)
    ('along the track', 'across the track', 'along the track', 'at 45° to the track')
    """
    angle = abs((wind_direction_deg - heading_deg + 90.0) % 180.0 - 90.0)
    if angle <= ALONG_TRACK_DEG:
        return "along the track"
    return "across the track" if angle >= 90.0 - ALONG_TRACK_DEG else f"at {angle:.3g}° to the track"


def _wind_direction_remark(no_wind: xr.Dataset, wind: xr.Dataset, wind_direction_deg: float | None,
                           leader_path) -> str:
    """The with-wind peak row's remark: the wind's direction (a scenario choice), and its effect on the straight leg.

    Every number comes from the arguments or the runs: the direction and
    the path's heading and turn start, the peak |u_cmd| before the turn in
    both runs, and when the peak with wind comes.
    """
    times, u = wind["time"].values, np.abs(_commands(wind))
    k, agent = np.unravel_index(np.argmax(u), u.shape)
    peak = f"the peak comes at t = {times[k]:.4g} s ({wind['agent'].values[agent]})"
    if wind_direction_deg is None:
        return f"{peak}; the paper gives the wind as a speed (eqs. 23-26), not its direction"
    text = (f"the paper gives the wind as a speed (eqs. 23-26), not its direction: the scenario's wind blows toward "
            f"{wind_direction_deg:g}°")
    if leader_path is None or leader_path.kind == "waypoints":
        return f"{text}; {peak}"
    straight = leader_path.turn_start if leader_path.kind == "turn" else math.inf
    relation = wind_to_track(wind_direction_deg, leader_path.heading_deg)
    leg, scope = ("", "along it") if math.isinf(straight) else (f" until its turn at {straight:g} s",
                                                                  "before the turn")
    before = [float(np.abs(_commands(ds))[ds["time"].values < straight].max(initial=0.0)) for ds in (wind, no_wind)]
    text += (f", {relation} of the leader's path (heading {leader_path.heading_deg:g}°){leg}; {scope} the peak "
             f"|u_cmd| is {before[0]:.3g} m/s^2 with wind and {before[1]:.3g} without")
    if leader_path.frame == "ground" and relation == "along the track":
        text += ("; along the track the wind changes only the ground speed, which the speed control absorbs, so it "
                 "adds no lateral command there, and acts on u once the headings turn across it")
    elif leader_path.frame == "ground" and relation == "across the track":
        text += "; across the track the leader crabs against every gust to hold its ground path, and the slots with it"
    return f"{text}; {peak} (docs/flight.md, section 6)"
