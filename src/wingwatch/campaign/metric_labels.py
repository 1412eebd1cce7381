"""What each metric a campaign keeps is and in which unit: one table for its files and its figures.

A batch file's metric variables carry it as netCDF (CF) attributes,
``long_name`` and ``units``, which ``ncdisp`` and ``ncreadatt`` show in
MATLAB; :func:`~wingwatch.campaign.seed_statistics.summarize` keeps them in
``summary.nc``, and the summary figures label their axes and titles from the
same entries (:func:`~wingwatch.campaign.summary_figures.metric_label`).

A fault metric that is an error or a size of f (``rmse``, ``mean_error``,
``fault_scale``, ...) is in the unit of its fault channel, which the point's
model gives (``fault_units``, docs/math.md) or not (the paper's: its fault
has no physical unit, the figures say "model units"). A variable holds one
unit for all its values (CF), so the file gives ``units`` when every fault
channel has the same known one, and otherwise says in ``comment`` which
channel is in which unit, or that the model gives none.

A swept scenario field is described here too (:func:`sweep_axis`: its axis
label and unit on the figures); its coordinate in the campaign's files gets
the same unit by the same rule (:func:`unit_attrs`): ``units`` where the
unit is one CF (udunits) reads (:data:`CF_UNITS`: s, m/s, 1/s, ...),
otherwise a ``comment`` with its text ("in UAVs", "in model units").
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["MetricLabel", "METRIC_LABELS", "metric_attrs", "FAULT_UNIT", "DIMENSIONLESS", "FRACTION", "COUNT",
           "CF_UNITS", "unit_attrs",
           "SweepAxis", "SWEEP_AXES", "FIELD_UNITS", "FILE_UNITS", "sweep_axis", "sweep_attrs",
           "METRIC_DEFINITIONS",
           "METRIC_DEFINITION_CHANGES"]

#: :attr:`MetricLabel.unit` of a metric in the unit of its fault channel (the model's ``fault_units``).
FAULT_UNIT = "fault channel's unit"
#: :attr:`MetricLabel.unit` of a ratio, a 0/1 flag or a count (CF's ``units = "1"``; no unit on the figures).
DIMENSIONLESS = "1"

#: The units of the tables here (metrics, sweep fields) that are valid CF (udunits) unit strings, written as
#: ``units``; any other ("UAVs", "model units", "deg", "m/s²") is said in a ``comment`` (:func:`unit_attrs`).
CF_UNITS = frozenset({DIMENSIONLESS, "%", "s", "Hz", "1/s", "m", "m/s", "rad", "rad/s"})


def unit_attrs(unit: str) -> dict[str, str]:
    """The netCDF (CF) attribute that gives ``unit``: ``units`` for a CF unit (:data:`CF_UNITS`), else a
    ``comment`` with its text; none for no unit ("").

    Parameters
    ----------
    unit : str
        A unit of the tables here (a :class:`MetricLabel`'s, a sweep field's).

    Examples
    --------
    >>> unit_attrs("m/s"), unit_attrs("UAVs"), unit_attrs("")
    ({'units': 'm/s'}, {'comment': 'in UAVs'}, {})
    """
    if not unit:
        return {}
    return {"units": unit} if unit in CF_UNITS else {"comment": f"in {unit}"}


@dataclass(frozen=True)
class MetricLabel:
    """How a campaign metric is described and measured.

    Parameters
    ----------
    description : str
        What it is, in words: the variable's ``long_name`` in the files and the figures' titles.
    axis : str
        Its axis label on the figures, without the unit (matplotlib mathtext).
    unit : str
        Its unit as CF's ``units`` reads it (``"s"``, ``"%"``), :data:`DIMENSIONLESS`,
        or :data:`FAULT_UNIT`.
    value_range : tuple, optional
        The values a run can take, (low, high; None: unbounded): :data:`FRACTION` for a 0/1 flag, whose mean
        over runs is a fraction, :data:`COUNT` for a count per run, whose mean is a rate per run; None for
        a quantity. The figures draw a bounded metric on an axis over its range (a rate's [0, 1]).
    non_negative : bool
        Whether no run can give it a negative value (an RMS, a |mean|, a time after the onset, a count, a
        ratio of magnitudes). With ``value_range``, it gives :attr:`bounds`, to which the confidence interval
        of its mean is clipped (``wingwatch.campaign.seed_statistics``).
    """

    description: str
    axis: str
    unit: str
    value_range: tuple[float, float | None] | None = None
    non_negative: bool = True

    @property
    def bounds(self) -> tuple[float | None, float | None]:
        """(low, high) that a mean over runs cannot pass (None: unbounded): 0 below for a non-negative metric,
        and :attr:`value_range`'s upper end (a fraction's 1)."""
        high = None if self.value_range is None else self.value_range[1]
        return (0.0 if self.non_negative else None, high)

    @property
    def figure_unit(self) -> str:
        """The unit the figures write in parentheses: none for a dimensionless metric, "model units" for a fault
        channel's unit (the figures of a campaign may mix models)."""
        return {DIMENSIONLESS: "", FAULT_UNIT: "model units"}.get(self.unit, self.unit)


#: :attr:`MetricLabel.value_range` of a 0/1 flag per run (its mean over runs a fraction) and of a count per run.
FRACTION = (0.0, 1.0)
COUNT = (0.0, None)

#: The edition of the metrics' definitions this code computes, recorded with each session in a campaign's
#: manifest (a session without it computed edition 1): a campaign resumed across a change mixes two definitions.
METRIC_DEFINITIONS = 2

#: What changed in each edition of the metrics' definitions (:data:`METRIC_DEFINITIONS`), by edition.
METRIC_DEFINITION_CHANGES = {
    2: "a fault whose onset is at or after the end of the run counts as no fault (scored from settle; its metrics "
       "were NaN), and disturbance_peak_ratio is the largest of the UAVs' own peak ratios (it was the ratio of the "
       "overall peaks)",
}

#: The statistics a campaign's summary gives of each metric at each sweep point: its ``statistic`` coordinate
#: and summary.csv's columns.
STATISTICS = ("n", "mean", "std", "q05", "q50", "q95", "ci_low", "ci_high")

#: Every metric a campaign can keep (``wingwatch.campaign.config.FAULT_METRICS``, the detection metrics of
#: ``wingwatch.detection.RATE_METRICS`` and the disturbance ratios), with e_f = f - f_hat over the metrics'
#: window (docs/metrics.md).
METRIC_LABELS = {
    "rmse": MetricLabel("RMS fault estimation error", r"RMS $e_f$", FAULT_UNIT),
    "max_abs_error": MetricLabel("largest fault estimation error", r"max $|e_f|$", FAULT_UNIT),
    "mean_abs_error": MetricLabel("mean absolute fault estimation error", r"mean $|e_f|$", FAULT_UNIT),
    "mean_error": MetricLabel("fault estimation bias", r"mean $e_f$", FAULT_UNIT, non_negative=False),
    "fault_scale": MetricLabel("fault scale", "max |f|", FAULT_UNIT),
    "fault_mean_abs": MetricLabel("mean absolute fault", "mean |f|", FAULT_UNIT),
    "relative_mean_abs_error_pct": MetricLabel("relative mean absolute fault estimation error",
                                               r"mean $|e_f|$ / max |f|", "%"),
    "relative_mean_error_pct": MetricLabel("relative average fault estimation error", r"|mean $e_f$| / max |f|",
                                           "%"),
    "convergence_time": MetricLabel("convergence time after the fault onset", "convergence time", "s"),
    "detection_delay": MetricLabel("fault detection delay after the fault onset", "detection delay", "s"),
    "crosstalk_hold": MetricLabel("part of the detection delay the crosstalk rule held the detection back",
                                  "crosstalk hold", "s"),
    "missed_detection": MetricLabel("missed fault detection (1 missed, 0 detected)", "missed detection",
                                    DIMENSIONLESS, FRACTION),
    "false_alarms": MetricLabel("false alarms (detections before the fault onset) per run", "false alarms",
                                DIMENSIONLESS, COUNT),
    "first_false_alarm": MetricLabel("time of the first false alarm", "first false alarm", "s"),
    "isolated": MetricLabel("fault isolated (1: the detection named exactly the faulty channels, 0 otherwise)",
                            "isolated", DIMENSIONLESS, FRACTION),
    "wrong_isolations": MetricLabel("detections of the fault naming a channel without a fault, per run",
                                    "wrong isolations", DIMENSIONLESS, COUNT),
    "disturbance_peak_ratio": MetricLabel("largest per-UAV disturbance peak ratio with / without wind (Fig. 13)",
                                          "peak |d| ratio", DIMENSIONLESS),
    "disturbance_pointwise_max_ratio": MetricLabel("largest pointwise disturbance ratio with / without wind",
                                                   "largest pointwise |d| ratio", DIMENSIONLESS),
    "disturbance_envelope_ratio_max": MetricLabel("largest 1 s envelope disturbance ratio with / without wind",
                                                  "largest 1 s envelope |d| ratio", DIMENSIONLESS),
}


def metric_attrs(name: str, fault_units: Mapping[str, str] | None = None) -> dict[str, str]:
    """The netCDF (CF) attributes of metric variable ``name``: ``long_name``, and ``units`` or a ``comment``.

    Parameters
    ----------
    name : str
        A metric of :data:`METRIC_LABELS`.
    fault_units : mapping of str to str, optional
        The unit of each fault channel, by name ('' where the model gives
        none): a metric in :data:`FAULT_UNIT` gets the one they share, else a
        ``comment`` naming them. None (not known: a summary of files written
        before metrics had attributes) gives such a metric its ``long_name``
        alone.

    Examples
    --------
    >>> metric_attrs("convergence_time")
    {'long_name': 'convergence time after the fault onset', 'units': 's'}
    >>> metric_attrs("rmse", {"f1": "m/s^2"})["units"]
    'm/s^2'
    >>> metric_attrs("rmse", {"f1": ""})["comment"]
    'in model units: the model gives its fault channels no unit (fault_units)'
    >>> metric_attrs("rmse", {"f1": "m/s^2", "f2": ""})["comment"]
    'in the unit of each fault channel: f1 m/s^2, f2 model units'
    """
    label = METRIC_LABELS[name]
    attrs = {"long_name": label.description}
    if label.unit != FAULT_UNIT:
        return attrs | unit_attrs(label.unit)
    if fault_units is None:
        return attrs
    units = set(fault_units.values())
    if len(units) == 1 and all(units):
        return attrs | {"units": units.pop()}
    if not any(units):
        return attrs | {"comment": "in model units: the model gives its fault channels no unit (fault_units)"}
    each = ", ".join(f"{fault} {unit or 'model units'}" for fault, unit in fault_units.items())
    return attrs | {"comment": f"in the unit of each fault channel: {each}"}


# sweep fields ----------------------------------------------------------
@dataclass(frozen=True)
class SweepAxis:
    """How the figures show a swept scenario field: axis label and unit, a value's text, the axis scale.

    Parameters
    ----------
    label : str
        Axis label, without the unit.
    unit : str
        Unit, written in parentheses after the label ("" for none).
    legend : str
        Text of one value in legends (format fields ``label``, ``value``, ``unit``).
    log_base : int, optional
        Draw the axis on a logarithmic scale of this base (numeric values only).
    yes, no : str
        Text of a boolean value, in legends and on the axis (format field ``label``).
    """

    label: str
    unit: str = ""
    legend: str = "{label} = {value}"
    log_base: int | None = None
    yes: str = "{label} on"
    no: str = "{label} off"

    def axis_label(self) -> str:
        """The axis label with its unit: ``formation size (UAVs)``."""
        return f"{self.label} ({self.unit})" if self.unit else self.label

    def tick(self, value) -> str:
        """A value on the axis: ``with wind``, ``star``, ``16``."""
        if isinstance(value, bool):
            return (self.yes if value else self.no).format(label=self.label)
        return _value_text(value)

    def describe(self, value) -> str:
        """A value in a legend or a point label: ``with wind``, ``star graph``, ``16 UAVs``."""
        if isinstance(value, bool):
            return self.tick(value)
        return self.legend.format(label=self.label, value=_value_text(value), unit=self.unit)


#: Axes of commonly swept scenario fields, by path; others get :func:`sweep_axis`'s default.
SWEEP_AXES = {
    "topology.n_agents": SweepAxis("formation size", "UAVs", "{value} UAVs", log_base=2),
    "topology.family": SweepAxis("communication graph", legend="{value} graph"),
    "flight.formation.shape": SweepAxis("formation shape", legend="{value} formation"),
    "estimator.gains": SweepAxis("estimator gains", legend="{value} gains"),
    # mu is the scalar of S = mu F^T (eq. 13), no weight; rho1 and rho2 weigh (eq. 9) the output estimation error
    # zeta1 = y - C x_hat of a UAV and the distributed one zeta2 (zeta1 against its neighbours', eq. 10)
    "estimator.mu": SweepAxis(r"fault-estimation scale $\mu$ ($S = \mu F^T$)", legend=r"$\mu$ = {value}"),
    "estimator.rho1": SweepAxis(r"weight $\rho_1$ of the output error $\zeta_1$", legend=r"$\rho_1$ = {value}"),
    "estimator.rho2": SweepAxis(r"weight $\rho_2$ of the distributed output error $\zeta_2$",
                                legend=r"$\rho_2$ = {value}"),
    "simulation.dt": SweepAxis("integration step", "s", "dt = {value} s"),
    "simulation.duration": SweepAxis("simulated time", "s", "{value} s"),
}

_SECONDS = ("onset", "duration", "dt", "record_dt", "settle", "hold")  # fields (last path part) in seconds

#: Units that the files give swept fields whose figure axes (:data:`SWEEP_AXES`) show none: the weights rho1,
#: rho2 of eq. 9 are pure numbers (CF's "1"); mu is in the model's units, as the set-up's mu is, since
#: S = mu F^T (eq. 13) turns the state into the fault's units (its axes name it by that equation).
FILE_UNITS = {"estimator.rho1": DIMENSIONLESS, "estimator.rho2": DIMENSIONLESS, "estimator.mu": "model units"}

#: Units of scenario fields swept under their sweep name, by path ("[*]": any list index), for the fields
#: that :data:`SWEEP_AXES` and the seconds of ``_SECONDS`` leave out. A fault is in the model's fault units
#: (f enters eq. 3 through F; the paper gives it no physical unit), as the fault metrics are.
FIELD_UNITS = {
    "disturbances.wind.constant_range": "m/s",
    "disturbances.wind.static_max_range": "m/s",
    "disturbances.wind.dynamic_max_range": "m/s",
    "disturbances.wind.gust_frequency_hz": "Hz",
    "disturbances.wind.direction_deg": "deg",
    "disturbances.wind.t0": "s",
    "disturbances.wind.t1": "s",
    "disturbances.wind.t2": "s",
    "disturbances.wind.sample_period": "s",
    "disturbances.damage.time_constant": "s",
    "disturbances.damage.sample_period": "s",
    "faults[*].amplitude": "model units",
    "faults[*].rate_constant": "1/s",
    "faults[*].angular_frequency": "rad/s",
    "faults[*].phase": "rad",
    "actuator_failures[*].value": "m/s²",
    "communication_failures[*].start": "s",
    "communication_failures[*].end": "s",
    # the design's pole region (wingwatch.design.DesignOptions); its other options (rho1, rho2, mu, gamma,
    # gain_bound, lmi_margin, backoff) are dimensionless or counts (sweep_points)
    "estimator.design.decay_rate": "1/s",
    "estimator.design.disk_center": "rad/s",
    "estimator.design.disk_radius": "rad/s",
}


def sweep_axis(name: str, path: str) -> SweepAxis:
    """How the figures show sweep parameter ``name`` (scenario field ``path``).

    A path of :data:`SWEEP_AXES` gets its entry; a switch ``X.enabled`` reads
    "with X" / "without X" (``disturbances.wind.enabled``: "with wind"); any
    other field is labelled by its sweep name, with its unit where
    :data:`FIELD_UNITS` knows it (m/s for the wind's speed ranges, the
    model's units for a fault amplitude) or in seconds if the field is one
    (onset, duration, dt, ...).

    Parameters
    ----------
    name : str
        The sweep parameter's name (its results coordinate).
    path : str
        The scenario field it sets.

    Examples
    --------
    >>> sweep_axis("wind", "disturbances.wind.enabled").tick(False)
    'without wind'
    >>> sweep_axis("onset", "faults[1].onset").axis_label()
    'onset (s)'
    >>> sweep_axis("static_max", "disturbances.wind.static_max_range").describe([-2.5, 2.5])
    'static max = [-2.5, 2.5] m/s'
    """
    if path in SWEEP_AXES:
        return SWEEP_AXES[path]
    head, _, field = path.rpartition(".")
    if field == "enabled" and head:
        switched = head.rpartition(".")[2]
        return SweepAxis(switched, yes=f"with {switched}", no=f"without {switched}")
    unit = FIELD_UNITS.get(re.sub(r"\[\d+\]", "[*]", path), "s" if field.split("[")[0] in _SECONDS else "")
    return SweepAxis(name.replace("_", " "), unit, "{label} = {value} {unit}" if unit else "{label} = {value}")




def _value_text(value) -> str:
    """A sweep value as the point labels write it: 1.2, line, [-2.5, 2.5]."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    return str(value)


def sweep_attrs(path: str) -> dict[str, str]:
    """The unit attributes of the coordinate of a sweep parameter setting scenario field ``path``: the unit of
    its axis (:func:`sweep_axis`), by :func:`unit_attrs`.

    Parameters
    ----------
    path : str
        The scenario field the parameter sets (``faults[1].rate_constant``).

    Examples
    --------
    The estimator's weights and mu, which the figures label without a unit,
    have the units of :data:`FILE_UNITS`, as in the set-up: rho1 and rho2
    are CF's ``units = "1"``, mu is in the model's units.

    >>> sweep_attrs("faults[1].rate_constant"), sweep_attrs("topology.n_agents"), sweep_attrs("estimator.rho1")
    ({'units': '1/s'}, {'comment': 'in UAVs'}, {'units': '1'})
    >>> sweep_attrs("estimator.mu")
    {'comment': 'in model units'}
    """
    return unit_attrs(FILE_UNITS[path] if path in FILE_UNITS else sweep_axis(path, path).unit)
