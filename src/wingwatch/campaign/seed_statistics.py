"""Statistics of a campaign over its runs (seeds), per sweep point, and the files and table that carry them.

For every kept metric and sweep point, over the runs that succeeded and gave
a finite value (``n`` of them; a convergence time is NaN when the estimate
never settles, and such runs are not counted):

- ``mean`` and ``std`` (sample standard deviation, ddof = 1);
- ``q05``, ``q50``, ``q95``: empirical quantiles (linear interpolation, numpy's default);
- ``ci_low``, ``ci_high``: the confidence interval of the mean at the level
  of ``attrs["confidence"]`` (95 % by default), mean -/+ t_{(1 + level) / 2,
  n-1} std / sqrt(n) (Student t; it assumes roughly
  normal means, which holds for the sample sizes of a campaign by the
  central limit theorem). It is clipped to the values the metric's
  mean can take (``MetricLabel.bounds``): at 0 for a metric that cannot be
  negative (an RMS, a relative |mean| error, a time), at 1 for a fraction (a
  missed detection's 0/1 flag): t's symmetric interval about a mean near a
  bound with a wide spread (a relative error of a small fault) passed it.

Here too are summary.nc and summary.csv, the printed table (:func:`render_summary_table`) and its notes: the
metrics not defined at a point, the points whose estimates diverge, the relative errors above 100 %. The
figures (:mod:`~wingwatch.campaign.summary_figures`) and the paper's numbers
(:mod:`~wingwatch.campaign.paper_numbers`) read these statistics and live apart, so that the statistics need
no plotting code; :mod:`wingwatch.campaign.summary` gathers all three.
"""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

import numpy as np
import xarray as xr
from scipy import stats

from wingwatch.campaign.batch import RATIO_VARIABLES
from wingwatch.campaign.metric_labels import METRIC_LABELS, STATISTICS, metric_attrs
from wingwatch.campaign.plan import DESIGN_FACTS
from wingwatch.campaign.store import STATUS_FAILED, STATUS_MISSING, STATUS_OK
from wingwatch.errors import ScenarioError, caller_stacklevel
from wingwatch.formatting import and_listed
from wingwatch.provenance import FILE_ATTRS, file_attrs

__all__ = ["summarize", "summary_rows", "write_summary", "metric_names", "sweep_coordinates", "render_summary_table",
           "undefined_notes", "undefined_reason", "WIND_ONLY", "divergence_notes", "large_relative_error_notes",
           "relative_error_note", "FAULT_SIZES", "DECAYED_FRACTION", "SMALL_FAULT_NOTE", "POOR_ESTIMATE_NOTE",
           "ERROR_ABOVE_FAULT_NOTE", "run_statistics", "relative_error_reason"]

_NOT_METRICS = ("status", "error_type", "error_message")


def metric_names(results: xr.Dataset) -> list[str]:
    """The per-run metric variables of a campaign results Dataset."""
    return [name for name, var in results.data_vars.items()
            if name not in _NOT_METRICS and not name.startswith("traj_") and var.dims[:2] == ("point", "run")]


def run_statistics(values: np.ndarray, confidence: float,
                bounds: tuple[float | None, float | None] = (None, None)) -> np.ndarray:
    """Statistics over axis 1 (runs) of ``values``; statistic last.

    Non-finite values (NaN: a failed run; infinity: a metric that overflowed)
    are left out of every statistic alike, and ``n`` counts the others.
    ``bounds``: (low, high) the values cannot pass (None: unbounded), to which
    the interval is clipped (:attr:`~wingwatch.campaign.metric_labels.MetricLabel.bounds`).
    """
    finite = np.isfinite(values)
    values = np.where(finite, values, np.nan)
    n = finite.sum(axis=1)
    total = np.where(finite, values, 0.0).sum(axis=1)
    mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
    squares = np.where(finite, (values - np.expand_dims(mean, 1)) ** 2, 0.0).sum(axis=1)
    std = np.where(n > 1, np.sqrt(squares / np.maximum(n - 1, 1)), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices give NaN quantiles, as intended
        quantiles = np.nanquantile(values, [0.05, 0.5, 0.95], axis=1)
    t = np.where(n > 1, stats.t.ppf(0.5 + confidence / 2, np.maximum(n - 1, 1)), np.nan)
    half = t * std / np.sqrt(np.maximum(n, 1))
    low, high = np.clip(mean - half, *bounds), np.clip(mean + half, *bounds)
    return np.stack([n.astype(float), mean, std, *quantiles, low, high], axis=-1)


def summarize(results: xr.Dataset, confidence: float = 0.95) -> xr.Dataset:
    """Per-point statistics of every metric of ``results``
    (from :func:`~wingwatch.campaign.store.load_campaign_results`).

    Returns a Dataset with one variable per metric, dims (point, ..., statistic),
    with the metric's ``long_name`` and ``units`` (:func:`_statistics_attrs`),
    and ``runs_ok``, ``runs_failed``, ``runs_missing`` per point. Its
    attributes are those of ``results`` (the campaign's name, file text,
    base scenario and seed, run indices, the versions that computed the
    runs), the one that began the campaign named ``campaign_wingwatch_version``
    (``wingwatch_version`` is the writer's, :func:`write_summary`'s), and
    ``confidence``. Warns (:class:`RuntimeWarning`) when the runs were
    computed by more than one wingwatch (a campaign resumed with other code).
    """
    if not 0 < confidence < 1:
        raise ScenarioError(f"confidence must be in (0, 1), got {confidence}")
    versions = results.attrs.get("batch_wingwatch_versions", "")
    if "," in versions:
        warnings.warn(f"the runs were computed by wingwatch {versions} (the campaign was resumed with another "
                      "version); each batch file's attribute wingwatch_version says which", RuntimeWarning,
                      stacklevel=caller_stacklevel())
    ok = results["status"] == STATUS_OK
    out = {}
    for name in metric_names(results):
        var = results[name].where(ok)
        table = run_statistics(var.values, confidence, METRIC_LABELS[name].bounds if name in METRIC_LABELS else
                            (None, None))
        dims = ("point",) + var.dims[2:] + ("statistic",)
        out[name] = (dims, table, _statistics_attrs(name, var.attrs))
    counts = {f"runs_{label}": ("point", (results["status"] == code).sum("run").values,
                                {"long_name": f"runs of the sweep point {meaning}", "units": "1"})
              for label, code, meaning in (("ok", STATUS_OK, "that succeeded"),
                                           ("failed", STATUS_FAILED, "that failed"),
                                           ("missing", STATUS_MISSING, "not run yet"))}
    coords = {name: coord for name, coord in results.coords.items() if "run" not in coord.dims}
    summary = xr.Dataset({**out, **counts}, coords={**coords, "statistic": list(STATISTICS)})
    attrs = {key: value for key, value in results.attrs.items() if key not in FILE_ATTRS}
    if "wingwatch_version" in results.attrs:
        attrs["campaign_wingwatch_version"] = results.attrs["wingwatch_version"]
    summary.attrs = {**attrs, "confidence": confidence}
    return summary


def _statistics_attrs(name: str, attrs: dict) -> dict:
    """The attributes of metric ``name``'s statistics in the summary: those of its variable in the results
    (``attrs``; ``units`` and ``long_name``, :func:`~wingwatch.campaign.metric_labels.metric_attrs`), filled
    in from the table where the batch files had none (written by earlier code), and a ``comment`` saying that
    the statistic ``n`` is a count: in the same array, but not in the metric's unit."""
    merged = {**(metric_attrs(name) if name in METRIC_LABELS else {}), **attrs}
    count = "statistic n: the number of runs with a finite value (a count, without the unit)"
    merged["comment"] = f"{merged['comment']}; {count}" if "comment" in merged else count
    return merged


#: The coordinates on ``point`` of campaign results read from the points' set-ups: summary.csv's columns after the
#: sweep parameters'.
_SETUP_FACTS = ("estimates_converge", *DESIGN_FACTS)

#: The coordinates on ``point`` of campaign results that are not sweep parameters.
_POINT_FACTS = ("point", "point_label", "has_wind", *_SETUP_FACTS)


def sweep_coordinates(ds: xr.Dataset) -> list[str]:
    """The names of the sweep parameters' coordinates of campaign results or their summary, in sweep order.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`~wingwatch.campaign.store.load_campaign_results` or :func:`summarize`.
    """
    return [c for c in ds.coords if c not in _POINT_FACTS and ds[c].dims == ("point",)]


def summary_rows(summary: xr.Dataset) -> list[dict]:
    """The summary as flat rows (point, point_label, one column per swept parameter, estimates_converge, gamma_d,
    certified_gamma, agent, fault, metric, statistics...).

    A swept parameter's value is that of its coordinate in summary.nc, in
    full (a random draw 2.0236432494005134, not the label's 2.02364): a
    number as a Python number (summary.csv writes its repr), text as text,
    a matrix as its JSON text. The count ``n`` is an int (summary.csv writes
    ``10``, not ``10.0``), the other statistics floats; the summary Dataset
    keeps them all as floats in one array.
    """
    rows = []
    parameters = {name: summary[name].values.tolist() for name in sweep_coordinates(summary)}
    for fact in _SETUP_FACTS:
        if fact in summary.coords:
            parameters[fact] = summary[fact].values.tolist()
    for name, var in summary.data_vars.items():
        if "statistic" not in var.dims:
            continue
        for point in range(summary.sizes["point"]):
            at_point = var.isel(point=point)
            extra = [d for d in at_point.dims if d != "statistic"]
            stacked = at_point.stack(cell=extra) if extra else at_point.expand_dims(cell=[0])
            for k in range(stacked.sizes["cell"]):
                cell = stacked.isel(cell=k)
                row = {"point": int(point), "point_label": str(summary["point_label"].values[point]),
                       **{parameter: values[point] for parameter, values in parameters.items()},
                       "agent": str(cell["agent"].values) if "agent" in extra else "",
                       "fault": str(cell["fault"].values) if "fault" in extra else "", "metric": name}
                row.update({s: int(v) if s == "n" else float(v) for s, v in zip(STATISTICS, cell.values)})
                rows.append(row)
    return rows


def write_summary(summary: xr.Dataset, out_dir: str | Path,
                  history: str = "wingwatch.campaign.summary.write_summary") -> list[Path]:
    """Write summary.nc and summary.csv (one row per point, agent, fault and metric: :func:`summary_rows`) to
    ``out_dir``.

    Parameters
    ----------
    summary : xarray.Dataset
        From :func:`summarize`.
    out_dir : path
        The folder (created if need be).
    history : str
        The command that writes them (``wingwatch campaign summarize mc``): summary.nc's ``history``, with
        ``wingwatch_version`` and ``date_created`` (:func:`~wingwatch.provenance.file_attrs`).
    """
    from wingwatch.results import completed_file, write_results

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [write_results(summary.assign_attrs(file_attrs(history)), out_dir / "summary.nc")]
    rows = summary_rows(summary)
    with completed_file(out_dir / "summary.csv") as tmp, tmp.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]) if rows else ["point"])
        writer.writeheader()
        writer.writerows(rows)
    return paths + [out_dir / "summary.csv"]


#: Why a disturbance ratio (:data:`~wingwatch.campaign.batch.RATIO_VARIABLES`) has no value at a point without wind.
WIND_ONLY = "defined with wind only"


def undefined_reason(name: str, summary: xr.Dataset, point: int) -> str | None:
    """Why the metric ``name`` is not defined at the sweep point ``point`` of ``summary``, or None where it is.

    The disturbance ratios compare the disturbance d with wind to d without
    it (docs/metrics.md, Fig. 13): at a point without wind (``has_wind`` 0)
    they are not defined, and NaN in every run (:data:`WIND_ONLY`).
    """
    if name in RATIO_VARIABLES.values() and "has_wind" in summary.coords and not summary["has_wind"].values[point]:
        return WIND_ONLY
    return None


#: The fault-size metrics that say why a relative error is above 100 %, where a campaign keeps them.
FAULT_SIZES = ("fault_scale", "fault_mean_abs")
#: Under this fraction of its max |f| over the error window, a fault's mean |f| there says it has decayed.
DECAYED_FRACTION = 0.1
#: A relative error above 100 % of a fault that has decayed in the window (its mean |f| a small part of max |f|).
SMALL_FAULT_NOTE = "above 100 %: the fault is small in the error window"
#: A relative error above 100 % of a fault that persists in the window: the error, not the fault, is large.
POOR_ESTIMATE_NOTE = "above 100 %: the error exceeds a fault that persists in the error window, a poor estimate"
#: A relative error above 100 % where the campaign keeps no fault_mean_abs to say which of the two it is.
ERROR_ABOVE_FAULT_NOTE = "above 100 %: the error exceeds the fault's max |f| in the error window"


def relative_error_reason(scale: float, mean_abs: float) -> str:
    """:data:`SMALL_FAULT_NOTE`, :data:`POOR_ESTIMATE_NOTE` or :data:`ERROR_ABOVE_FAULT_NOTE`, for a fault of max
    |f| ``scale`` and mean |f| ``mean_abs`` over the error window (:func:`relative_error_note`)."""
    if not (np.isfinite(scale) and scale > 0 and np.isfinite(mean_abs)):
        return ERROR_ABOVE_FAULT_NOTE
    return SMALL_FAULT_NOTE if mean_abs < DECAYED_FRACTION * scale else POOR_ESTIMATE_NOTE


def relative_error_note(scale: float, mean_abs: float) -> str:
    """What a relative error above 100 % says, from the fault's max |f| (``scale``, fault_scale) and mean |f|
    (``mean_abs``, fault_mean_abs) over the error window (medians over runs, in the fault's unit; NaN: not kept).

    A mean |f| under :data:`DECAYED_FRACTION` of max |f| (follower 3's -2 exp(-0.2 t): 1.3 %) is a fault
    that has decayed to near zero over most of the window: it is small there (:data:`SMALL_FAULT_NOTE`). One
    that persists (the leader's 0.5 cos t: 64 %, a step: 100 %) is not small: the error is larger than the
    fault, a poor estimate (:data:`POOR_ESTIMATE_NOTE`). Without mean |f| the note says only what the value
    says (:data:`ERROR_ABOVE_FAULT_NOTE`).
    """
    reason = relative_error_reason(scale, mean_abs)
    if reason == ERROR_ABOVE_FAULT_NOTE:
        return f"{reason} (median max|f| = {scale:.2g})" if np.isfinite(scale) else reason
    share = f"median mean |f| = {100.0 * mean_abs / scale:.2g} % of max|f| = {scale:.2g}"
    return f"{reason} ({'it has decayed: ' if reason == SMALL_FAULT_NOTE else ''}{share})"


def large_relative_error_notes(summary: xr.Dataset) -> list[str]:
    """A note per relative error (``*_pct``) of a sweep point, UAV and fault channel whose median over the runs is
    above 100 %, for the table: the figures' remark (:func:`relative_error_note`) on the cell it is about.

    Such a value (3.42e+03 % for follower 3's -2 exp(-0.2 t), about 0.01 once its window starts) is no poor
    estimate when the fault has decayed in the window, and is one when the fault persists there (the
    leader's 0.5 cos t against wind): the note says which from the cell's medians of ``fault_scale`` and
    ``fault_mean_abs`` where the summary keeps them.

    Parameters
    ----------
    summary : xarray.Dataset
        From :func:`summarize`.
    """
    notes = []
    sizes = {name: summary[name].sel(statistic="q50") for name in FAULT_SIZES if name in summary}
    for name in (n for n in summary.data_vars if n.endswith("_pct") and "statistic" in summary[n].dims):
        medians = summary[name].sel(statistic="q50")
        for index in zip(*np.nonzero(np.nan_to_num(medians.values, nan=0.0) > 100.0)):
            where = dict(zip(medians.dims, index))
            cell = ", ".join(f"{summary[dim].values[k]}" for dim, k in where.items() if dim != "point")
            scale, mean_abs = (float(sizes[size].values[index]) if size in sizes else math.nan
                               for size in FAULT_SIZES)
            notes.append(f"sweep point {summary['point_label'].values[where['point']]}, {cell}: {name} median "
                         f"{float(medians.values[index]):.3g} %, {relative_error_note(scale, mean_abs)}")
    return notes


def divergence_notes(summary: xr.Dataset) -> list[str]:
    """A note per sweep point whose estimates diverge (coordinate ``estimates_converge`` 0), for the table.

    Such a point's runs succeed when their values stay finite (an error of
    3e125 after 40 s): they are counted and summarized as any others, and
    the note says what the statistics describe.

    Parameters
    ----------
    summary : xarray.Dataset
        From :func:`summarize`.
    """
    if "estimates_converge" not in summary.coords:
        return []
    diverging = np.flatnonzero(summary["estimates_converge"].values == 0)
    return [f"sweep point {summary['point_label'].values[point]}: the estimation error system is not stable "
            "(eq. 14 not Hurwitz on its graph, or dt too long for it), or its open-loop unstable plant grows until "
            "round-off swamps the estimates within the run (warned of when the campaign was checked): its estimates "
            "diverge, and the statistics of its runs describe that divergence" for point in diverging]


def undefined_notes(summary: xr.Dataset) -> list[str]:
    """A note per set of metrics that the table (:func:`render_summary_table`) leaves out at some sweep points,
    as they are not defined there (:func:`undefined_reason`): the points, the metrics and why, the points that
    leave out the same metrics for the same reason named together.

    Parameters
    ----------
    summary : xarray.Dataset
        From :func:`summarize`.
    """
    names = [name for name, var in summary.data_vars.items() if "statistic" in var.dims]
    points: dict[tuple[str, tuple[str, ...]], list[str]] = {}
    for point in range(summary.sizes["point"]):
        by_reason: dict[str, list[str]] = {}
        for name in names:
            reason = undefined_reason(name, summary, point)
            if reason and not summary[name].isel(point=point).sel(statistic="n").any():
                by_reason.setdefault(reason, []).append(name)
        for reason, metrics in by_reason.items():
            points.setdefault((reason, tuple(metrics)), []).append(str(summary["point_label"].values[point]))
    notes = []
    for (reason, metrics), labels in points.items():
        where = ("every sweep point" if len(labels) == summary.sizes["point"] > 1 else f"sweep point {labels[0]}"
                 if len(labels) == 1 else f"{len(labels)} sweep points ({'; '.join(labels)})")
        one = len(metrics) == 1
        notes.append(f"{and_listed(metrics)} {'is' if one else 'are'} {reason}: left out of the table at {where}; "
                     f"summary.csv keeps {'its' if one else 'their'} rows, with n = 0 and the statistics nan")
    return notes


def render_summary_table(summary: xr.Dataset, digits: int = 4) -> list[list[str]]:
    """Rows of strings (point, agent, fault, metric, n, mean, std, q05, q50, q95, CI) for printing.

    A metric not defined at a point (:func:`undefined_reason`: the
    disturbance ratios without wind) is left out there, rather than listed
    as n = 0 and nan; :func:`undefined_notes` says which and why, and
    summary.csv keeps every row.
    """
    out = []
    for row in summary_rows(summary):
        if row["n"] == 0 and undefined_reason(row["metric"], summary, row["point"]):
            continue
        g = f".{digits}g"
        out.append([row["point_label"], row["agent"], row["fault"], row["metric"], f"{int(row['n'])}",
                    f"{row['mean']:{g}}", f"{row['std']:{g}}", f"{row['q05']:{g}}", f"{row['q50']:{g}}",
                    f"{row['q95']:{g}}", f"[{row['ci_low']:{g}}, {row['ci_high']:{g}}]"])
    return out
