"""Statistics of a campaign over its runs (seeds), per sweep point; tables, figures, paper rows.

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
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr
from scipy import stats

from wingwatch.campaign.batch import RATIO_VARIABLES
from wingwatch.campaign.metric_labels import (FIELD_UNITS, METRIC_LABELS, STATISTICS, SWEEP_AXES, SweepAxis,
                                              metric_attrs, sweep_axis)
from wingwatch.campaign.plan import DESIGN_FACTS
from wingwatch.campaign.store import STATUS_FAILED, STATUS_MISSING, STATUS_OK
from wingwatch.errors import ScenarioError, caller_stacklevel
from wingwatch.formatting import and_listed
from wingwatch.provenance import FILE_ATTRS, file_attrs
from wingwatch.report import PAPER_FAULT_ERROR_PCT, ComparisonRow

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from wingwatch.plots import FigureFiles, FigureJob

__all__ = ["summarize", "summary_rows", "render_summary_table", "undefined_notes", "write_summary",
           "write_summary_figures", "summary_figure_jobs", "valueless_figures", "summary_datasets", "plot_distribution",
           "plot_versus",
           "paper_campaign_rows", "seeds_reaching", "metric_names", "metric_label", "sweep_axis", "SweepAxis",
           "STATISTICS", "sweep_coordinates", "divergence_notes", "large_relative_error_notes",
           "relative_error_note", "SMALL_FAULT_NOTE", "POOR_ESTIMATE_NOTE", "ERROR_ABOVE_FAULT_NOTE",
           "DECAYED_FRACTION",
           "METRIC_LABELS", "SWEEP_AXES", "FIELD_UNITS", "MAX_HISTOGRAMS", "MAX_BOX_ROWS", "PAPER_FAULT_ERROR_PCT",
           "PAPER_DISTURBANCE_RATIO"]

_NOT_METRICS = ("status", "error_type", "error_message")


def metric_names(results: xr.Dataset) -> list[str]:
    """The per-run metric variables of a campaign results Dataset."""
    return [name for name, var in results.data_vars.items()
            if name not in _NOT_METRICS and not name.startswith("traj_") and var.dims[:2] == ("point", "run")]


def _statistics(values: np.ndarray, confidence: float,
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
    """Per-point statistics of every metric of ``results`` (from :func:`load_campaign_results`).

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
        table = _statistics(var.values, confidence, METRIC_LABELS[name].bounds if name in METRIC_LABELS else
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


# figures ---------------------------------------------------------------
#: Most sweep points drawn as overlaid histograms; beyond, a box and strip plot per point.
MAX_HISTOGRAMS = 3

#: Most box rows of a distribution panel (the first sweep points; the title says how many are left out):
#: the panel grows by a row's height per point up to them (40 rows: 7.2 in).
MAX_BOX_ROWS = 40

_COLUMN = 3.5  # in: figure width of one journal column (a page's: that of the figure size, _page())
_PANEL_HEIGHT, _TITLE_HEIGHT, _LEGEND_LINE = 2.3, 0.5, 0.19  # in
_COLUMN_PANEL_HEIGHT = 1.9  # in: a panel's height in a single-column figure (wingwatch.plots.figure_settings)
_BOX_ROW, _BOX_MARGIN = 0.16, 0.8  # in: a box row (8 pt labels, 0.05 in apart), a box panel's title and x axis
_MIN_PANEL_WIDTH, _LABEL_MARGIN = 2.0, 0.4  # in: a panel's data at the least, y ticks and figure edge
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
_PAPER = "Shen et al. (2021)"


def metric_label(name: str, unit: bool = True) -> str:
    """The axis label of metric ``name``, with its unit in parentheses (see :data:`METRIC_LABELS`).

    A metric not in the table is labelled by its name, in % for a name
    ending in ``_pct`` and in s for one ending in ``_time``.

    Parameters
    ----------
    name : str
        A metric variable of the campaign results.
    unit : bool
        Append the unit.

    Examples
    --------
    >>> metric_label("convergence_time")
    'convergence time (s)'
    >>> metric_label("detection_delay_time"), metric_label("overshoot_pct")
    ('detection delay time (s)', 'overshoot (%)')
    """
    _, label, unit_text = _metric_text(name)
    return f"{label} ({unit_text})" if unit and unit_text else label


def _metric_text(name: str) -> tuple[str, str, str]:
    """(description, axis label, unit on the figures) of a metric."""
    if name in METRIC_LABELS:
        label = METRIC_LABELS[name]
        return label.description, label.axis, label.figure_unit
    if name.endswith("_pct"):
        words = name[:-4].replace("_", " ")
        return words, words, "%"
    words = name.replace("_", " ")
    return words, words, "s" if name.endswith("_time") else ""


def _metric_title(name: str, before: str = "", after: str = "") -> str:
    """A figure title around the metric's description; e_f is defined where the axis label uses it."""
    description, label, _ = _metric_text(name)
    title = f"{before}{description}{after}"
    return title[0].upper() + title[1:] + (r", $e_f=f-\hat{f}$" if "e_f" in label else "")


@dataclass(frozen=True)
class _Parameter:
    """A parameter that varies over the sweep points: coordinate name, axis, value per point."""

    name: str
    axis: SweepAxis
    values: list
    random: bool = False  # drawn (uniform, log_uniform, integers), not a grid's values

    @property
    def categorical(self) -> bool:
        """Booleans, strings and lists: placed side by side, never joined by a line."""
        return not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


def _decoded(values: np.ndarray, encoding: str | None = None) -> list:
    """Python values of a point coordinate: numbers and text as they are, JSON text (``encoding`` "json", or
    none given: results of earlier versions kept every non-number as JSON) decoded."""
    if values.dtype != object or encoding == "text":
        return values.tolist()
    out = []
    for value in values:
        try:
            out.append(json.loads(value) if isinstance(value, str) else value)
        except ValueError:
            out.append(value)
    return out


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


def _varying_parameters(summary: xr.Dataset) -> list[_Parameter]:
    """The swept parameters with more than one value (fixed overrides left out)."""
    parameters = []
    for c in sweep_coordinates(summary):
        if len(set(map(str, summary[c].values))) > 1:
            values = _decoded(summary[c].values, summary[c].attrs.get("encoding"))
            parameters.append(_Parameter(c, sweep_axis(c, str(summary[c].attrs.get("path", c))), values,
                                         _random(summary[c], values)))
    return parameters


def _random(coordinate: xr.DataArray, values: list) -> bool:
    """Whether a swept parameter is a random axis: as its coordinate's attribute ``sweep`` says ("random" or
    "grid", from the campaign file), or, in results of earlier code that lack it, guessed from the values:
    some float has more than 4 significant digits (a draw of uniform, log_uniform; a grid's values are those
    the campaign file writes, 0.25, 1.2, 16)."""
    sweep = coordinate.attrs.get("sweep")
    if sweep is not None:
        if sweep not in ("random", "grid"):
            raise ScenarioError(f"sweep parameter {coordinate.name}: attribute sweep = {sweep!r}, expected "
                                "'random' or 'grid'")
        return sweep == "random"
    return any(isinstance(v, float) and float(f"{v:.4g}") != v for v in values)


def _point_labels(parameters: list[_Parameter], n_points: int) -> list[str]:
    """Legend text of every sweep point: ``star graph, 16 UAVs``; a parameter's numbers (a random one's draws:
    0.326738) to 3 significant digits (0.327), or more where they would read the same, so that the labels of a
    random sweep's box rows stay readable (summary.csv has the values)."""
    if not parameters:
        return ["all runs"] * n_points
    values = [_rounded(p.values) for p in parameters]
    return [", ".join(p.axis.describe(v[k]) for p, v in zip(parameters, values)) for k in range(n_points)]


def _rounded(values: list) -> list:
    """Floats to the fewest significant digits, 3 at least, that keep distinct values apart; others as they are."""
    distinct = len({json.dumps(v) for v in values})
    for digits in range(3, 6):
        rounded = [float(f"{v:.{digits}g}") if isinstance(v, float) else v for v in values]
        if len({json.dumps(v) for v in rounded}) == distinct:
            return rounded
    return values


def _formation_order(label: str) -> tuple[int, int, str]:
    """Sort key of an agent label: the leader, then followers by number, then any other label."""
    if label == "L":
        return (0, 0, label)
    return (1, int(label[1:]), label) if label[:1] == "F" and label[1:].isdigit() else (2, 0, label)


def _panel_agents(var: xr.DataArray) -> list:
    """The agents given panels: in formation order (as a campaign's results list them; those written by hand
    may sort them as text, F10 before F2), the first ``MAX_AGENT_PANELS`` of them."""
    from wingwatch.plots import MAX_AGENT_PANELS

    return sorted(var["agent"].values.tolist(), key=lambda a: _formation_order(str(a)))[:MAX_AGENT_PANELS]


def _agents_note(var: xr.DataArray) -> str:
    """What the title says when some agents get no panel ("" when all do)."""
    from wingwatch.plots import MAX_AGENT_PANELS

    if "agent" not in var.dims or var.sizes["agent"] <= MAX_AGENT_PANELS:
        return ""
    return f" ({MAX_AGENT_PANELS} of {var.sizes['agent']} UAVs; choose them with [metrics] agents)"


def _cells(var: xr.DataArray) -> list[tuple[str, dict]]:
    """(panel title, selection) of each agent/fault cell of a metric variable (agents: :func:`_panel_agents`)."""
    from wingwatch.plots import agent_title

    extra = [d for d in var.dims if d not in ("point", "run", "statistic")]
    cells = []
    values = [_panel_agents(var) if d == "agent" else var[d].values.tolist() for d in extra]
    for combo in itertools.product(*values):
        selection = dict(zip(extra, combo))
        parts = [agent_title(str(v)) if d == "agent" else f"{d} {v}" for d, v in selection.items()
                 if d == "agent" or var.sizes[d] > 1]
        cells.append((", ".join(parts), selection))
    return cells


def _point_colours(parameters: list[_Parameter], n_points: int, boxes: bool, summary: xr.Dataset | None = None
                   ) -> list[str]:
    """A colour per sweep point: its own as a histogram; as a box, that of its :func:`_grouping` parameter's value.

    The box rows are labelled, so colour only groups them (by graph family,
    say, or by the grid axis of a random sweep); boxes without such a
    parameter (a single parameter's, or randomly sampled ones') share one
    colour. Two histograms of a point without wind and one with (``has_wind`` of ``summary``: a paper study)
    take the case colours of Figs. 13 and 16 (:data:`wingwatch.plots.CASE_COLOURS`: without wind black, with
    wind grey), not the blue and orange of F1 and F2.
    """
    if not boxes:
        wind = summary["has_wind"].values.astype(bool) if summary is not None and "has_wind" in summary else None
        if wind is not None and n_points == 2 and wind.sum() == 1:
            from wingwatch.plots import CASE_COLOURS

            return [CASE_COLOURS[int(w)] for w in wind]
        return [_colour(k) for k in range(n_points)]
    grouping = _grouping(parameters, n_points)
    if grouping is None:
        return [_colour(0)] * n_points
    keys = [json.dumps(v) for v in grouping.values]
    order = list(dict.fromkeys(keys))
    return [_colour(order.index(key)) for key in keys]


def _grouping(parameters: list[_Parameter], n_points: int) -> _Parameter | None:
    """The first parameter that groups the points: 2 to ``len(_MARKERS)`` values, shared by several points
    (a grid axis crossed with others, not a single grid axis nor a randomly sampled one, even one whose draws
    repeat: integers); None without one."""
    for parameter in parameters:
        distinct = len({json.dumps(v) for v in parameter.values})
        if not parameter.random and 1 < distinct <= len(_MARKERS) and distinct < n_points:
            return parameter
    return None


def _colour(k: int) -> str:
    """Colour of sweep point or series ``k``: the project's colour-blind-safe series palette, in order."""
    from wingwatch.plots import SERIES_COLOURS

    return SERIES_COLOURS[k % len(SERIES_COLOURS)]


@dataclass
class _Layout:
    """A figure's panels and the axes that holds its legend (a spare panel or a row below)."""

    figure: Figure
    axes: list
    legend_host: object | None
    legend_columns: int


def _single_column() -> bool:
    """Whether single-column figures are drawn (:func:`wingwatch.plots.figure_settings`)."""
    from wingwatch.plots import current_settings

    return current_settings().column


def _page() -> float:
    """The widest figure (in): a double-column page, or a column for single-column figures."""
    from wingwatch.plots import current_settings

    return current_settings().width


def _panel_height() -> float:
    """Height (in) of a row of panels: less in a single-column figure, whose text is smaller."""
    return _COLUMN_PANEL_HEIGHT if _single_column() else _PANEL_HEIGHT


def _columns(n_panels: int) -> int:
    """Panel columns: one for one panel, 2 up to 4 panels, else 3; one in a single-column figure."""
    return 1 if n_panels == 1 or _single_column() else 2 if n_panels <= 4 else 3


def _width(n_panels: int, label_width: float = 0.0, columns: int | None = None) -> float:
    """Figure width: a column for one panel, a page for more (or ``columns`` of panels); wider, up to a page,
    when y tick labels ``label_width`` in wide (of the first column's panels) would leave the data less than
    ``_MIN_PANEL_WIDTH`` (long point labels of box rows), rounded up to a quarter inch."""
    cols = columns or _columns(n_panels)
    need = np.ceil(4 * _needed_width(label_width, cols)) / 4 if label_width else 0.0
    return float(min(_page(), max(_COLUMN if cols == 1 and n_panels == 1 else _page(), need)))


def _needed_width(label_width: float, columns: int) -> float:
    """Figure width (in) giving ``columns`` panels ``_MIN_PANEL_WIDTH`` of data beside labels ``label_width`` wide."""
    return label_width + _LABEL_MARGIN + columns * _MIN_PANEL_WIDTH


def _text_width(texts: list[str], size: float) -> float:
    """Width in inches of the widest of ``texts`` at font ``size`` (points) in the current style's font."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    return max((TextPath((0, 0), text, size=size, prop=FontProperties()).get_extents().width
                for text in texts if text.strip()), default=0.0) / 72.0


def _wrapped(text: str, width: float, size: float, separator: str = " ") -> list[str]:
    """``text`` broken after ``separator`` into lines at most ``width`` in wide at font ``size`` (points);
    a part wider than that keeps a line of its own."""
    lines: list[str] = []
    for part in text.split(separator):
        if lines and _text_width([lines[-1] + separator + part], size) <= width:
            lines[-1] += separator + part
        else:
            lines.append(part)
    return [line + separator.rstrip() if k < len(lines) - 1 else line for k, line in enumerate(lines)]


def _layout(n_panels: int, legend_entries: int, share_y: bool = False, panel_height: float | None = None,
            width: float | None = None, columns: int | None = None) -> _Layout:
    """A column-wide figure for one panel, a page-wide one with 2 (up to 4 panels) or 3 columns (or ``width``,
    ``columns``), ``panel_height`` per row of panels."""
    from wingwatch.plots import current_settings, new_figure

    cols = columns or _columns(n_panels)
    panel_height = panel_height or _panel_height()
    rows = -(-n_panels // cols)
    spare = rows * cols - n_panels
    legend_columns = 1 if cols == 1 or spare else 2
    legend_row = bool(legend_entries) and not spare
    legend_height = (-(-legend_entries // legend_columns) * _LEGEND_LINE + 0.1) if legend_row else 0.0
    title_height = _TITLE_HEIGHT if current_settings().titles else 0.1
    size = (width or _width(n_panels, columns=cols), rows * panel_height + legend_height + title_height)
    figure = new_figure(size, column=size)  # sized for the figure size in force already
    grid = figure.add_gridspec(rows + legend_row, cols, height_ratios=[panel_height] * rows
                               + ([legend_height] if legend_row else []))
    axes = []
    for k in range(n_panels):
        axes.append(figure.add_subplot(grid[k // cols, k % cols], sharey=axes[0] if share_y and axes else None))
        if share_y and k % cols:
            axes[-1].tick_params(labelleft=False)
    host = None
    if legend_entries:
        host = figure.add_subplot(grid[rows, :] if legend_row else grid[rows - 1, cols - spare:])
        host.set_axis_off()
    return _Layout(figure, axes, host, legend_columns)


def _caption(summary: xr.Dataset, statistic: str = "") -> str:
    """A figure's provenance: campaign, runs per point (``1 run``, ``4 runs``, ``3-4 runs``), statistic."""
    runs = summary["runs_ok"].values
    low, high = int(runs.min()), int(runs.max())
    counted = f"{low} run{'' if low == 1 else 's'}" if low == high else f"{low}-{high} runs"
    return f"{summary.attrs.get('campaign', 'campaign')}, {counted} per point" + (f"; {statistic}" if statistic else "")


#: The versus figures' note on a metric whose interval :func:`_statistics` clipped somewhere.
CLIPPED_NOTE = "intervals clipped to the values a mean can take (0 and up; a fraction at most 1)"


def _clipped_note(statistics: xr.DataArray) -> list[str]:
    """[:data:`CLIPPED_NOTE`] when some interval of a metric's ``statistics`` (a panel's, or all) was clipped
    (:func:`_statistics`): one of its ends lies closer to the mean than the other; else []."""
    low, mean, high = (statistics.sel(statistic=s).values for s in ("ci_low", "mean", "ci_high"))
    with np.errstate(invalid="ignore"):
        clipped = np.any(np.abs((high - mean) - (mean - low)) > 1e-9 * np.maximum(np.abs(high), 1.0))
    return [CLIPPED_NOTE] if clipped else []


def _statistic(summary: xr.Dataset, name: str) -> str:
    """What a versus figure draws: the mean and its confidence interval, or the mean alone where a point has a
    single value (one run, or one finite value), from which no interval can be drawn."""
    confidence = f"{100 * float(summary.attrs.get('confidence', 0.95)):.3g}\N{NO-BREAK SPACE}%\N{NO-BREAK SPACE}CI"
    n = summary[name].sel(statistic="n").values
    n = n[n > 0]
    if n.size and n.max() <= 1:  # the caption says "1 run per point" already, or not
        return "mean, no interval" if summary["runs_ok"].values.max() <= 1 else "mean (1 value per point: no interval)"
    if n.size and n.min() <= 1:
        return f"mean and {confidence} (none from 1 value)"
    return f"mean and {confidence}"


def _finish(layout: _Layout, title: str, caption: str) -> Figure:
    """The figure's legend in its host (none without one) and its title: what, then :func:`_caption`
    (:func:`wingwatch.plots.finish_figure`)."""
    from wingwatch.plots import finish_figure

    return finish_figure(layout.figure, layout.axes if layout.legend_host is not None else [], title, caption,
                         legend_axes=layout.legend_host, columns=layout.legend_columns, mark_order=())


_NOTE_SIZE = 7.0  # pt: the least a journal prints


def _note(ax, lines: list[str], width: float | None = None) -> None:
    """Remarks on a panel, in small grey type below its x label, each wrapped to ``width`` in (default: the
    panel's share of the figure's width less its y labels), so that it stays under its panel."""
    if lines:
        if width is None:
            width = ax.get_figure().get_figwidth() / ax.get_subplotspec().get_gridspec().ncols - 0.6
        lines = [wrapped for line in lines for wrapped in _wrapped(line, width, _NOTE_SIZE)]
        ax.annotate("\n".join(lines), (0.5, 0.0), xycoords=ax.xaxis.label, xytext=(0, -2),
                    textcoords="offset points", ha="center", va="top", fontsize=_NOTE_SIZE, color="#555555")


def _report_data(ax, drawn: bool) -> None:
    """:func:`wingwatch.plots.report_data`: whether a panel's helper drew data on it."""
    from wingwatch.plots import report_data

    report_data(ax, drawn)


_EMPTY_SIZE = 7.5  # pt


def _empty(ax, text: str, keep_y: bool = False) -> None:
    """A panel without any value: the reason in its middle, wrapped to the panel's width, no ticks (but the y
    ones with ``keep_y``).

    The ticks are hidden, not removed, so that panels sharing the axis keep
    theirs. (matplotlib's own wrapping, to the figure's width, let a long
    reason overflow its panel, and constrained layout then collapsed the
    axes to make room for it.) It draws no data
    (:func:`wingwatch.plots.report_data`): a figure of such panels only is not written.
    """
    _report_data(ax, False)
    width = ax.get_figure().get_figwidth() / ax.get_subplotspec().get_gridspec().ncols - 1.0  # less y labels
    lines = [wrapped for line in text.split("\n") for wrapped in _wrapped(line, width, _EMPTY_SIZE)]
    ax.text(0.5, 0.5, "\n".join(lines), transform=ax.transAxes, ha="center", va="center", fontsize=_EMPTY_SIZE,
            color="#555555")
    ax.tick_params(bottom=False, labelbottom=False)
    if not keep_y:
        ax.tick_params(left=False, labelleft=False)
    ax.grid(False)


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


def _no_value_reason(name: str, summary: xr.Dataset, point: int) -> str:
    """Why a metric has no finite value at a sweep point (for one agent/fault cell)."""
    if not summary["runs_ok"].values[point]:
        return "no run succeeded"
    if reason := undefined_reason(name, summary, point):
        return reason
    if name.startswith("relative_"):
        return "no fault (max|f| = 0 in the error window)"
    if name == "convergence_time":
        return "never converged"
    return "no finite value"


def _point_reasons(name: str, summary: xr.Dataset, has_value) -> list[str | None]:
    """Per sweep point, why it has no value (None where it has one)."""
    return [None if present else _no_value_reason(name, summary, point) for point, present in enumerate(has_value)]


def _by_reason(reasons: list[str | None], names: list[str]) -> dict[str, list[str]]:
    """The names of the points (or series) without a value, grouped by reason."""
    grouped: dict[str, list[str]] = {}
    for reason, label in zip(reasons, names):
        if reason is not None:
            grouped.setdefault(reason, []).append(label)
    return grouped


def _missing_text(reasons: dict[str, list[str]], everywhere: bool) -> list[str]:
    """Notes on what has no value: for a whole panel its reason, or the points counted per reason when they are
    several (naming every point there overflowed the panel); else the names per reason."""
    if everywhere and len(reasons) == 1:
        return [f"no value: {next(iter(reasons))}"]
    if everywhere:
        return _counted_text(reasons, sum(len(points) for points in reasons.values()))
    return [f"{', '.join(points)}: no value ({reason})" for reason, points in reasons.items()]


def _counted_text(reasons: dict[str, list[str]], total: int) -> list[str]:
    """``3 of 8 points: no value (no run succeeded)`` per reason of ``reasons`` (the points without a value)."""
    return [f"{len(points)} of {total} points: no value ({reason})" for reason, points in reasons.items()]


def _missing_count(name: str, summary: xr.Dataset, has_value) -> list[str]:
    """Notes counting the points without a value, per reason: ``3 of 8 points: no value (no run succeeded)``."""
    return _counted_text(_by_reason(_point_reasons(name, summary, has_value), [""] * len(has_value)), len(has_value))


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


def _relative_error_reason(scale: float, mean_abs: float) -> str:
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
    reason = _relative_error_reason(scale, mean_abs)
    if reason == ERROR_ABOVE_FAULT_NOTE:
        return f"{reason} (median max|f| = {scale:.2g})" if np.isfinite(scale) else reason
    share = f"median mean |f| = {100.0 * mean_abs / scale:.2g} % of max|f| = {scale:.2g}"
    return f"{reason} ({'it has decayed: ' if reason == SMALL_FAULT_NOTE else ''}{share})"


def _fault_sizes(results: xr.Dataset) -> xr.Dataset | None:
    """The kept :data:`FAULT_SIZES` of the runs that succeeded (NaN for the others), or None: none kept."""
    kept = [name for name in FAULT_SIZES if name in results]
    return results[kept].where(results["status"] == STATUS_OK) if kept else None


def _size_medians(sizes: xr.Dataset | None, points) -> tuple[float, float]:
    """The medians of max |f| and mean |f| over the runs of ``points`` of one cell's ``sizes`` (NaN: not kept)."""
    if sizes is None:
        return math.nan, math.nan
    chosen = sizes.isel(point=list(points))
    return tuple(float(np.nanmedian(chosen[name].values)) if name in chosen and np.isfinite(chosen[name].values)
                 .any() else math.nan for name in FAULT_SIZES)


def _large_relative_note(name: str, medians, sizes: xr.Dataset | None) -> list[str]:
    """Remarks when a relative error is mostly above 100 % at some point (its ``medians`` over runs, NaN where
    none): why (:func:`relative_error_note`), from the cell's kept fault sizes (``sizes``, (point, run), or
    None), one remark per reason over the points it holds for."""
    medians = np.asarray(medians, dtype=float)
    above = np.flatnonzero(np.nan_to_num(medians, nan=0.0) > 100.0)
    if not name.endswith("_pct") or not above.size:
        return []
    kinds: dict[str, list[int]] = {}
    for point in above.tolist():
        kinds.setdefault(_relative_error_reason(*_size_medians(sizes, [point])), []).append(point)
    return [relative_error_note(*_size_medians(sizes, points)) for points in kinds.values()]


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


def _spans_decades(values: np.ndarray, decades: int = 1) -> bool:
    """Positive values over ``decades`` decades or more: drawn on a logarithmic axis."""
    return bool(values.size) and bool((values > 0).all()) and values.max() >= 10.0 ** decades * values.min()


def _log_axis(ax, which: str, values: np.ndarray) -> None:
    """A base-10 logarithmic axis; over three decades or less its ticks are at 1, 2 and 5 times powers of 10,
    fewer where their labels would run together (:func:`_fitting_log_locator`).

    (matplotlib would label its minor ticks then, and their labels overlap.)
    """
    from matplotlib.ticker import FuncFormatter, NullFormatter

    getattr(ax, f"set_{which}scale")("log")
    axis = getattr(ax, f"{which}axis")
    if not _spans_decades(values, decades=3):
        axis.set_major_locator(_fitting_log_locator(which, _tick_size(which)))
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        axis.set_minor_formatter(NullFormatter())


def _fitting_log_locator(which: str, size: float):
    """Ticks of a logarithmic axis at 1, 2 and 5 times powers of 10, or at 1 and 3 times, or at powers of 10
    (every one, every other, ...): the densest whose ``{value:g}`` labels (font ``size``, pt) stay apart along
    the ``which`` axis as drawn, so measured at every draw, after the layout.

    (Over 2.5 decades of a 2 in panel the 1-2-5 labels ran together: "1002000 5001000".)
    """
    from matplotlib.ticker import Locator

    class FittingLogLocator(Locator):
        _SUBS = ((1.0, 2.0, 5.0), (1.0, 3.0), (1.0,))

        def __init__(self, which: str, size: float):
            self.which, self.size = which, size  # the tick labels' font size (pt), of the style in force

        def __call__(self):
            return self.tick_values(*self.axis.get_view_interval())

        def tick_values(self, vmin, vmax):
            vmin, vmax = sorted((float(vmin), float(vmax)))
            if not vmin > 0:
                return np.array([])
            decades = np.arange(np.floor(np.log10(vmin)), np.ceil(np.log10(vmax)) + 1)
            candidates = [[s * 10.0 ** d for d in decades for s in subs] for subs in self._SUBS]
            candidates += [[10.0 ** d for d in decades if d % stride == 0] for stride in range(2, decades.size + 1)]
            ticks = []
            for ticks in ([t for t in c if vmin <= t * (1 + 1e-9) and t <= vmax * (1 + 1e-9)] for c in candidates):
                if self._apart(ticks, vmin, vmax):
                    break
            return np.array(ticks)

        def _apart(self, ticks: list[float], vmin: float, vmax: float) -> bool:
            """Whether the labels of ``ticks`` stay apart on the drawn axis: half their font size between
            neighbours along x, a fifth between lines (1.2 font sizes high) along y."""
            if len(ticks) < 2 or vmax <= vmin:
                return True
            box = self.axis.axes.bbox
            length = (box.width if self.which == "x" else box.height) * 72.0 / self.axis.axes.get_figure().dpi
            at = (np.log10(ticks) - np.log10(vmin)) / (np.log10(vmax) - np.log10(vmin)) * length  # points
            sizes = ([72.0 * _text_width([f"{t:g}"], self.size) for t in ticks] if self.which == "x"
                     else [1.2 * self.size] * len(ticks))
            gap = (0.5 if self.which == "x" else 0.2) * self.size
            return all(a1 - a0 >= (s0 + s1) / 2 + gap
                       for a0, a1, s0, s1 in zip(at, at[1:], sizes, sizes[1:]))

    return FittingLogLocator(which, size)


def _fitting_linear_locator(size: float):
    """Ticks of a linear x axis as matplotlib's (``MaxNLocator`` with its 1-2-2.5-5 steps), fewer where their
    labels, as the axis formats them (font ``size``, pt), would run together, measured at every draw.

    (matplotlib leaves room for labels of about three characters: the boxes of a leader's RMS error over 0.0417
    to 0.0435 were ticked every 0.00025, "0.041750.042000.04225" in a 2.9 in panel.)
    """
    from matplotlib.ticker import Locator, MaxNLocator

    class FittingLinearLocator(Locator):
        def __init__(self, size: float):
            self.size = size  # the tick labels' font size (pt), of the style in force

        def __call__(self):
            return self.tick_values(*self.axis.get_view_interval())

        def tick_values(self, vmin, vmax):
            vmin, vmax = sorted((float(vmin), float(vmax)))
            box = self.axis.axes.bbox
            length = box.width * 72.0 / self.axis.axes.get_figure().dpi  # points
            for nbins in range(9, 0, -1):
                ticks = MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10]).tick_values(vmin, vmax)
                shown = ticks[(ticks >= vmin - 1e-9 * (vmax - vmin)) & (ticks <= vmax + 1e-9 * (vmax - vmin))]
                if len(shown) < 2 or vmax <= vmin:
                    break
                texts = self.axis.get_major_formatter().format_ticks(shown)
                at = (shown - vmin) / (vmax - vmin) * length
                sizes = [72.0 * _text_width([text], self.size) for text in texts]
                if all(a1 - a0 >= (s0 + s1) / 2 + 0.5 * self.size
                       for a0, a1, s0, s1 in zip(at, at[1:], sizes, sizes[1:])):
                    break
            return ticks

    return FittingLinearLocator(size)


def _bin_edges(samples: list[np.ndarray], log: bool) -> np.ndarray:
    """Common bin edges of a panel's histograms: 8-40 bins, as narrow as numpy's 'auto' bins of the narrowest point.

    Binning each point on its own would draw a narrow distribution as a
    hairline next to a wide one; common bins as wide as the wide one's would
    put the narrow one in one bin. The outer edges enclose every value:
    ``10 ** log10(x)`` can land just inside ``x`` (0.24719597021382902 comes
    back as ...905), and np.histogram would leave such a smallest or largest
    run out of the panel.
    """
    data = [np.log10(s) if log else s for s in samples if s.size]
    low, high = min(float(d.min()) for d in data), max(float(d.max()) for d in data)
    if low == high:
        pad = 0.05 * abs(low) or 0.5
        low, high = low - pad, high + pad
    widths = [np.diff(np.histogram_bin_edges(d, bins="auto")[:2])[0] for d in data if np.ptp(d) > 0]
    count = int(np.clip(np.ceil((high - low) / min(widths)), 8, 40)) if widths else 8
    edges = np.linspace(low, high, count + 1)
    return _enclosing(10.0 ** edges if log else edges, samples)


def _enclosing(edges: np.ndarray, samples: list[np.ndarray]) -> np.ndarray:
    """``edges`` with the outer ones moved out to the smallest and largest value where they fall inside."""
    present = [s for s in samples if s.size]
    edges[0] = min(edges[0], min(float(s.min()) for s in present))
    edges[-1] = max(edges[-1], max(float(s.max()) for s in present))
    return edges


def _histograms(ax, samples: list[np.ndarray], labels: list[str], colours: list[str], log: bool) -> None:
    """One outlined histogram per sweep point, all on the same bin edges."""
    from matplotlib.colors import to_rgba
    from matplotlib.ticker import MaxNLocator

    _report_data(ax, any(values.size for values in samples))
    edges = _bin_edges(samples, log)
    for k, values in enumerate(samples):
        if values.size:
            ax.hist(values, bins=edges, histtype="stepfilled", facecolor=to_rgba(colours[k], 0.3),
                    edgecolor=colours[k], linewidth=1.0, label=labels[k] if len(labels) > 1 else None)
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: 0, 1, not 0.0, 0.2, ..., 1.0


def _boxes(ax, samples: list[np.ndarray], labels: list[str], colours: list[str],
           reasons: list[str | None]) -> None:
    """A box (quartiles, whiskers 1.5 IQR) and the runs as dots per sweep point, first point on top."""
    from matplotlib.colors import to_rgba

    _report_data(ax, any(values.size for values in samples))
    rows = len(samples) - 1 - np.arange(len(samples))
    rng = np.random.default_rng(0)  # jitter only
    for k, values in enumerate(samples):
        if not values.size:
            continue
        colour = colours[k]
        ax.boxplot(values, positions=[rows[k]], orientation="horizontal", widths=0.6, showfliers=False,
                   patch_artist=True, boxprops={"facecolor": to_rgba(colour, 0.25), "edgecolor": colour},
                   medianprops={"color": colour, "linewidth": 1.4}, whiskerprops={"color": colour},
                   capprops={"color": colour})
        ax.scatter(values, rows[k] + rng.uniform(-0.22, 0.22, values.size), s=3, color=colour, alpha=0.5,
                   linewidths=0, zorder=3)
    for row, reason in zip(rows, reasons):
        if reason is not None:
            ax.text(0.02, row, f"no value: {reason}", transform=ax.get_yaxis_transform(), va="center",
                    fontsize=_NOTE_SIZE, color="#555555")
    ax.set_yticks(rows, labels)
    ax.set_ylim(-0.6, len(samples) - 0.4)
    ax.grid(False, axis="y")


@dataclass(frozen=True)
class _BoxRows:
    """The row labels of box panels, the header naming their values ("" for none), the panel columns and the
    labels' width (in)."""

    labels: list[str]
    header: str
    columns: int
    label_width: float

    def data_width(self, figure_width: float) -> float:
        """Width (in) of a panel's data in a figure ``figure_width`` wide."""
        return (figure_width - self.label_width - _LABEL_MARGIN) / self.columns


def _box_rows(parameters: list[_Parameter], n_points: int, kept: int, n_panels: int) -> _BoxRows:
    """Row labels that leave every panel ``_MIN_PANEL_WIDTH`` of data in a page: the point labels
    (``static max = [-2.5, 2.5] m/s, $\\mu$ = 0.468``) where they do; else the values alone
    (``[-2.5, 2.5]; 0.468``) under a header naming them (``static max (m/s); fault-estimation scale $\\mu$``),
    in one column of panels if two or three still leave less.

    (Three parameters' labels, 4.5 in, left two panels 0.5-1 in of a 7 in page: the x labels ran together.)
    """
    size, columns = _tick_size("y"), _columns(n_panels)
    labels = _point_labels(parameters, n_points)[:kept]
    width = _text_width(labels, size)
    if _needed_width(width, columns) <= _page() or not parameters:
        return _BoxRows(labels, "", columns, width)
    values = [_rounded(p.values) for p in parameters]
    labels = ["; ".join(p.axis.tick(v[k]) for p, v in zip(parameters, values)) for k in range(kept)]
    names = [p.axis.axis_label() for p in parameters]
    width = max(_text_width(labels, size), _text_width(names, size))
    if _needed_width(width, columns) > _page():
        columns = 1
    return _BoxRows(labels, "\n".join(_wrapped("; ".join(names), width, size, separator="; ")), columns, width)


def _row_header(ax, header: str) -> None:
    """The names of the row labels' values, above them (right-aligned to the panel's left edge)."""
    from matplotlib.transforms import offset_copy

    ax.set_ylabel(header, rotation=0, ha="right", va="bottom", fontsize=_tick_size("y"))
    ax.yaxis.set_label_coords(0.0, 1.0, transform=offset_copy(ax.transAxes, ax.get_figure(), x=-3.5, y=3.0,
                                                                units="points"))


def _row_order(parameters: list[_Parameter], n_points: int) -> list[int]:
    """The sweep points in the order a distribution lists them: grouped by the grid's values (in the order they
    first come), the draws of the random axes sorted by value within each group.

    A campaign's points come in draw order (2.02, 2.9, 1.29), which rows of
    a distribution read as a sequence; without a random axis, the points' own order.

    Examples
    --------
    >>> from wingwatch.campaign.metric_labels import sweep_axis
    >>> grid = _Parameter("wind", sweep_axis("wind", "disturbances.wind.enabled"), [False] * 3 + [True] * 3)
    >>> drawn = _Parameter("amp", sweep_axis("amp", "faults[1].amplitude"), [2.02, 2.9, 1.29] * 2, random=True)
    >>> _row_order([drawn, grid], 6)
    [2, 0, 1, 5, 3, 4]
    """
    drawn = [p for p in parameters if p.random and not p.categorical]
    if not drawn:
        return list(range(n_points))
    keys = [json.dumps([p.values[k] for p in parameters if p not in drawn]) for k in range(n_points)]
    rank = {key: position for position, key in enumerate(dict.fromkeys(keys))}
    return sorted(range(n_points), key=lambda k: (rank[keys[k]], *(float(p.values[k]) for p in drawn)))


def _in_row_order(results: xr.Dataset, summary: xr.Dataset, parameters: list[_Parameter], references: dict):
    """``results``, ``summary``, ``parameters`` and the ``references``' points in :func:`_row_order`."""
    order = _row_order(parameters, results.sizes["point"])
    if order == sorted(order):
        return results, summary, parameters, references
    position = {point: k for k, point in enumerate(order)}
    return (results.isel(point=order), summary.isel(point=order),
            [replace(p, values=[p.values[k] for k in order]) for p in parameters],
            {key: [replace(r, point=position[r.point]) for r in refs] for key, refs in references.items()})


def _distribution_figure(results: xr.Dataset, summary: xr.Dataset, name: str, parameters: list[_Parameter],
                         references: dict) -> Figure:
    """hist_<metric>: the metric's distribution over runs at every sweep point, a panel per agent/fault; a
    random axis's draws sorted within each grid value (:func:`_row_order`)."""
    results, summary, parameters, references = _in_row_order(results, summary, parameters, references)
    n_points = results.sizes["point"]
    boxes = n_points > MAX_HISTOGRAMS
    kept = min(n_points, MAX_BOX_ROWS) if boxes else n_points  # the first points, a box row each
    ok = results["status"] == STATUS_OK
    var = results[name].where(ok).isel(point=slice(0, kept))
    sizes = _fault_sizes(results)
    sizes = None if sizes is None else sizes.isel(point=slice(0, kept))
    labels = _point_labels(parameters, n_points)[:kept]
    colours = _point_colours(parameters, n_points, boxes, summary)[:kept]
    cells = _cells(var)
    shown = sum(len(references.get(_reference_key(name, selection), ())) for _, selection in cells)
    rows = _BoxRows(labels, "", _columns(len(cells)), 0.0)
    if boxes:
        rows = _box_rows(parameters, n_points, kept, len(cells))
        labels = rows.labels
    size = {"share_y": True, "panel_height": max(_panel_height(), kept * _BOX_ROW + _BOX_MARGIN),
            "width": _width(len(cells), rows.label_width, rows.columns), "columns": rows.columns} if boxes else {}
    layout = _layout(len(cells), (0 if boxes or len(labels) == 1 else len(labels)) + shown, **size)
    data_width = rows.data_width(layout.figure.get_figwidth()) if boxes else None
    for ax, (title, selection) in zip(layout.axes, cells):
        if rows.header and ax.get_subplotspec().is_first_col():
            _row_header(ax, rows.header)
        cell = var.sel(selection).transpose("point", "run").values
        samples = [row[np.isfinite(row)] for row in cell]
        reasons = _point_reasons(name, summary, [s.size > 0 for s in samples])
        ax.set_title(title)
        if not any(s.size for s in samples):
            _empty(ax, "\n".join(_missing_text(_by_reason(reasons, labels), everywhere=True)), keep_y=boxes)
            continue
        values = np.concatenate(samples)
        log = _spans_decades(values)
        if boxes:
            _boxes(ax, samples, labels, colours, reasons)
        else:
            _histograms(ax, samples, labels, colours, log)
        _reference_lines(ax, references.get(_reference_key(name, selection), ()), colours)
        if log:
            _log_axis(ax, "x", values)
        else:
            ax.xaxis.set_major_locator(_fitting_linear_locator(_tick_size("x")))
        ax.set_xlabel(metric_label(name))
        cell_sizes = None if sizes is None else sizes.sel(selection)
        _note(ax, ([] if boxes else _missing_text(_by_reason(reasons, labels), everywhere=False))
              + _large_relative_note(name, [np.median(s) if s.size else np.nan for s in samples], cell_sizes),
              width=data_width)
    left_out = f" (the first {kept} of {n_points} sweep points)" if kept < n_points else ""
    return _finish(layout, _metric_title(name, before="distribution of the ") + _agents_note(var) + left_out,
                   _caption(summary))


def _tick_size(axis: str) -> float:
    """Font size (points) of the current style's tick labels of ``axis`` ("x" or "y")."""
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties

    return FontProperties(size=rcParams[f"{axis}tick.labelsize"]).get_size_in_points()


#: Longest tick text of a categorical sweep axis; longer values (matrices) are ticked "value 1", "value 2", ...
MAX_TICK_CHARACTERS = 24


def _positions(parameter: _Parameter) -> tuple[np.ndarray, list[str]]:
    """Axis coordinate of every point (category index, the value, or its logarithm) and the tick texts.

    Categories keep the sweep's order (booleans: False first); values whose
    text is longer than :data:`MAX_TICK_CHARACTERS` are ticked by their
    place in the sweep ("value 2": the second value of the campaign file).
    A numeric axis gets a tick at each value when there are at most 8 of
    them and they are a grid's (not ``random``: random draws, 1.05485,
    1.28899, ..., ticked each ran together), else matplotlib's ticks.
    """
    if parameter.categorical:
        keys = [json.dumps(v) for v in parameter.values]
        order = list(dict.fromkeys(keys))
        if all(isinstance(v, bool) for v in parameter.values):
            order.sort()  # "false" < "true"
        ticks = [parameter.axis.tick(json.loads(k)) for k in order]
        if max(map(len, ticks)) > MAX_TICK_CHARACTERS:  # a matrix: its text would run over the other panels
            ticks = [f"value {k + 1}" for k in range(len(order))]
        return np.array([order.index(k) for k in keys], dtype=float), ticks
    values = np.asarray(parameter.values, dtype=float)
    base = _log_base(parameter)
    distinct = sorted(set(parameter.values))
    ticks = [parameter.axis.tick(v) for v in distinct] if len(distinct) <= 8 and not parameter.random else []
    return (np.log(values) / np.log(base) if base else values), ticks


def _log_base(parameter: _Parameter) -> int | None:
    """The logarithm base of a numeric parameter's axis: the SweepAxis's, 10 over two decades, else None."""
    if parameter.categorical:
        return None
    values = np.asarray(parameter.values, dtype=float)
    return parameter.axis.log_base or (10 if _spans_decades(values, decades=2) else None)


def _dodged(u: np.ndarray, group: int, n_groups: int, base: int | None, step: float) -> np.ndarray:
    """Data x of axis coordinates ``u``, shifted sideways per group so that equal series stay visible:
    ``step`` (axis coordinates, :func:`_group_step`) between neighbouring groups, centred on the true x."""
    shifted = u + (group - (n_groups - 1) / 2) * step
    return base ** shifted if base else shifted


def _group_step(sweep: _Sweep, parameter: _Parameter) -> float:
    """The sideways step between neighbouring groups of a versus figure, a fraction of the span of the axis
    coordinates (:func:`_positions`); 0 where the points are drawn at their true x.

    Groups are set apart only where two points share an x (equal series, or
    random draws crossed with a grid axis: each draw once per grid value, the
    groups' error bars on top of each other): a randomly sampled parameter
    alone gives every point its own, and shifting them drew points visibly
    off their values. A grouped scatter's step is at most 2.5 % of the axis;
    series' a fraction of the closest values' spacing (a category's width
    along a categorical axis). A coloured scatter is never shifted.
    """
    u = _positions(parameter)[0]
    distinct = np.unique(u)
    if len(sweep.groups) < 2 or distinct.size == u.size or sweep.shade is not None \
            or (sweep.scatter and parameter.categorical):
        return 0.0
    if sweep.scatter:
        return min(0.025, 0.1 / len(sweep.groups))
    spacing = float(np.diff(distinct).min()) if distinct.size > 1 else 1.0
    return min(0.08, 0.5 / len(sweep.groups)) * spacing / (float(np.ptp(u)) or 1.0)


def _shift_note(step: float, parameter: _Parameter) -> str:
    """The caption's note that the groups are drawn off their true x (:func:`_group_step`), along a numeric axis:
    along a categorical one, markers side by side at their category are read as such."""
    return f"; groups {100 * step:.2g} % of the x axis apart" if step and not parameter.categorical else ""


def _groups(others: list[_Parameter], n_points: int) -> dict[str, list[int]]:
    """The points of each combination of the other parameters' values (one line or marker series each)."""
    groups: dict[str, list[int]] = {}
    for point in range(n_points):
        groups.setdefault(", ".join(o.axis.describe(o.values[point]) for o in others), []).append(point)
    return groups


def _drawable(var: xr.DataArray, parameter: _Parameter) -> bool:
    """Some panel has a mean at two or more values of the parameter (else the figure shows nothing)."""
    means = var.sel(statistic="mean")
    keys = np.array([json.dumps(v) for v in parameter.values])
    for _, selection in _cells(var):
        finite = np.isfinite(means.sel(selection).values)
        if np.unique(keys[finite]).size > 1:
            return True
    return False


@dataclass(frozen=True)
class _Sweep:
    """How a versus figure tells its points apart: a series per group, or, for a random sweep (or other
    parameters of many values), one scatter at the true x, grouped by ``groups`` or coloured by ``shade``."""

    groups: dict[str, list[int]]
    scatter: bool = False
    shade: _Parameter | None = None  # coloured by this parameter's value, with a colour bar

    def norm(self):
        """The colour scale of ``shade``: logarithmic where its axis would be."""
        from matplotlib.colors import LogNorm, Normalize

        values = np.asarray(self.shade.values, dtype=float)
        return (LogNorm if _log_base(self.shade) else Normalize)(values.min(), values.max())


#: Colour map of the points of a random sweep by a parameter's value (perceptually uniform, colour-blind safe).
SHADE_MAP = "viridis"


def _sweep(others: list[_Parameter], n_points: int) -> _Sweep:
    """A series per combination of the other parameters' values while they are few (up to ``len(_MARKERS)``)
    and hold several points each; else one scatter, grouped by a grid parameter (:func:`_grouping`) or
    coloured by the first numeric other parameter (the draws of a random one)."""
    groups = _groups(others, n_points)
    if len(groups) <= len(_MARKERS) and (len(groups) == 1 or max(map(len, groups.values())) > 1):
        return _Sweep(groups)
    grouping = _grouping(others, n_points)
    if grouping is not None:
        return _Sweep(_groups([grouping], n_points), scatter=True)
    return _Sweep(_groups([], n_points), scatter=True, shade=next((o for o in others if not o.categorical), None))


def _versus_figure(summary: xr.Dataset, name: str, parameter: _Parameter, others: list[_Parameter],
                   references: dict, sizes: xr.Dataset | None = None) -> Figure:
    """<metric>_vs_<parameter>: mean and CI of the metric against one parameter, a series per other values
    (or one scatter, :func:`_sweep`); of a parameter at two or more of whose values some panel has values
    (:func:`_drawable`).
    """
    var = summary[name]
    sweep = _sweep(others, summary.sizes["point"])
    cells = _cells(var)
    shown = any(references.get(_reference_key(name, selection)) for _, selection in cells)
    caption = _caption(summary, _statistic(summary, name) + _shift_note(_group_step(sweep, parameter), parameter))
    title, width = _versus_title(name, parameter, var, len(cells), caption)
    layout = _layout(len(cells), (len(sweep.groups) if 1 < len(sweep.groups) <= len(_MARKERS) else 0) + shown,
                     width=width)
    shaded = None
    for ax, (panel, selection) in zip(layout.axes, cells):
        ax.set_title(panel)
        shaded = _versus_panel(ax, summary, name, selection, parameter, sweep,
                               references.get(_reference_key(name, selection), ()),
                               None if sizes is None else sizes.sel(selection)) or shaded
    _bounded_y(layout.axes, var, name)
    if shaded is not None:
        layout.figure.colorbar(shaded, ax=layout.axes, label=sweep.shade.axis.axis_label(), aspect=30, pad=0.02)
    return _finish(layout, title, caption)


def _versus_title(name: str, parameter: _Parameter, var: xr.DataArray, n_panels: int,
                  caption: str) -> tuple[str, float]:
    """Title and width of a versus figure, the title in two lines at most: "<metric> against <parameter>",
    a one-panel figure widened up to 1.5 columns for it; else without "against ..." (the x axis names the
    parameter) in the narrowest figure that holds it."""
    from wingwatch.plots import _title_text, title_characters

    note = _agents_note(var)
    narrowest = _width(n_panels)
    for title, widest in ((_metric_title(name, after=f" against {parameter.axis.label}") + note,
                           min(_page(), max(narrowest, 1.5 * _COLUMN))), (_metric_title(name) + note, _page())):
        for width in np.arange(narrowest, widest + 0.01, 0.25):
            if _title_text(title, caption, title_characters(width)).count("\n") < 2:
                return title, float(width)
    return title, float(widest)


def _versus_panel(ax, summary: xr.Dataset, name: str, selection: dict, parameter: _Parameter, sweep: _Sweep,
                  references, sizes: xr.Dataset | None = None):
    """One agent/fault panel of a versus figure: a series per group (or the scatter), the paper's values,
    notes (points without a value, a relative error above 100 %: ``sizes``, the runs' fault sizes). Returns the
    scatter coloured by ``sweep.shade`` (for the colour bar), if drawn."""
    cell = summary[name].sel(selection)
    mean = cell.sel(statistic="mean").values
    if not np.isfinite(mean).any():
        reasons = _by_reason(_point_reasons(name, summary, [False] * mean.size),
                             _point_labels(_varying_parameters(summary), mean.size))
        _empty(ax, "\n".join(_missing_text(reasons, everywhere=True)))
        return None
    u, ticks = _positions(parameter)
    base = _log_base(parameter)
    step = _group_step(sweep, parameter) * (float(np.ptp(u)) or 1.0)
    shaded = None
    if sweep.scatter:
        finite = [p for p in range(mean.size) if np.isfinite(mean[p])]
        group = {p: g for g, points in enumerate(sweep.groups.values()) for p in points}
        shade = None if sweep.shade is None else np.asarray(sweep.shade.values, dtype=float)
        x = _strip(u, finite, lambda p: (group[p], p if shade is None else shade[p])) if parameter.categorical \
            else base ** u if base else u.copy()
        for g, (key, points) in enumerate(sweep.groups.items()):
            drawn = [p for p in points if np.isfinite(mean[p])]
            if step:  # random draws crossed with a grid: each group set aside, else one's bars hide another's
                x[drawn] = _dodged(u[drawn], g, len(sweep.groups), base, step)
            if drawn and shade is None:  # open markers: a group's points do not hide another's at the same place
                _series(ax, cell, drawn, x[drawn], g, "none", key or None, open_markers=True)
            elif drawn:
                shaded = _shaded(ax, cell, drawn, x[drawn], shade[drawn], sweep.norm())
        notes = _missing_count(name, summary, np.isfinite(mean))
        empty = [key for key, points in sweep.groups.items() if key and not np.isfinite(mean[points]).any()]
        notes += [f"none at {', '.join(empty)}"] if empty else []
    else:
        absent = []  # per group: why it has no value, or None
        for g, (key, points) in enumerate(sweep.groups.items()):
            drawn = [p for p in sorted(points, key=lambda p: u[p]) if np.isfinite(mean[p])]
            absent.append(None if drawn else _no_value_reason(name, summary, points[0]))
            if drawn:
                _series(ax, cell, drawn, _dodged(u[drawn], g, len(sweep.groups), base, step), g,
                        "-" if not parameter.categorical and len(drawn) > 1 else "none", key or "campaign mean",
                        single=len(sweep.groups) == 1)
        notes = _missing_text(_by_reason(absent, list(sweep.groups)), everywhere=False)
        named = np.zeros(mean.size, dtype=bool)  # the points of the groups named as without any value
        for reason, points in zip(absent, sweep.groups.values()):
            named[points] = reason is not None
        notes += _missing_count(name, summary, np.isfinite(mean) | named)  # the others, counted
    notes += _large_relative_note(name, cell.sel(statistic="q50").values, sizes) + _clipped_note(cell)
    _reference_marks(ax, references, base ** u if base else u)
    _parameter_axis(ax, parameter, ticks, base)
    ax.set_ylabel(metric_label(name))
    _scale_y(ax, cell)
    _note(ax, notes)
    return shaded


def _strip(u: np.ndarray, points: list[int], key) -> np.ndarray:
    """x of the points of a categorical axis in a scatter: each at its category, those of a category spread
    evenly over 0.6 of its width in the order of ``key`` (their group, then the colour's value)."""
    x = u.astype(float).copy()
    for category in np.unique(u[points]):
        members = sorted((p for p in points if u[p] == category), key=key)
        if len(members) > 1:
            x[members] = category + np.linspace(-0.3, 0.3, len(members))
    return x


def _shaded(ax, cell: xr.DataArray, points: list[int], x: np.ndarray, values: np.ndarray, norm):
    """Means as one scatter coloured by ``values`` (:data:`SHADE_MAP`), their confidence intervals grey."""
    _report_data(ax, bool(points))
    mean = cell.sel(statistic="mean").values[points]
    low, high = (cell.sel(statistic=s).values[points] for s in ("ci_low", "ci_high"))
    ax.errorbar(x, mean, yerr=np.vstack([mean - low, high - mean]), fmt="none", ecolor="#9E9E9E",
                elinewidth=0.8, capsize=2.0, zorder=2)
    return ax.scatter(x, mean, c=values, cmap=SHADE_MAP, norm=norm, s=18, edgecolors="#333333", linewidths=0.4,
                      zorder=3)


def _series(ax, cell: xr.DataArray, points: list[int], x: np.ndarray, group: int, linestyle: str,
            label: str | None, open_markers: bool = False, single: bool = False) -> None:
    """Means with their confidence intervals as error bars; a line only along a numeric parameter; black when it is
    the ``single`` series (no colour to tell apart: the blue of the first would read as F1's)."""
    _report_data(ax, bool(points))
    mean = cell.sel(statistic="mean").values[points]
    low, high = (cell.sel(statistic=s).values[points] for s in ("ci_low", "ci_high"))
    ax.errorbar(x, mean, yerr=np.vstack([mean - low, high - mean]), color="#000000" if single else _colour(group),
                marker=_MARKERS[group % len(_MARKERS)], markersize=5 if open_markers else 4, linestyle=linestyle,
                linewidth=0.9, elinewidth=0.9, capsize=2.5, label=label,
                **({"markerfacecolor": "none", "markeredgewidth": 1.0} if open_markers else {}))


def _parameter_axis(ax, parameter: _Parameter, ticks: list[str], base: int | None) -> None:
    """Label, scale and ticks of the swept parameter's axis."""
    from matplotlib.ticker import NullLocator

    ax.set_xlabel(parameter.axis.axis_label())
    if parameter.categorical:
        ax.set_xticks(range(len(ticks)), ticks)
        ax.set_xlim(-0.5, len(ticks) - 0.5)
        ax.grid(False, axis="x")
        return
    if base:
        ax.set_xscale("log", base=base)
    if ticks:
        ax.set_xticks(sorted(set(parameter.values)), ticks)
        ax.xaxis.set_minor_locator(NullLocator())


def _scale_y(ax, cell: xr.DataArray) -> None:
    """A logarithmic value axis when the intervals are positive and span a decade or more; a bounded metric's
    stays linear over its range (:func:`_bounded_y`)."""
    if _value_range(str(cell.name)) is not None:
        return
    ends = cell.sel(statistic=["ci_low", "ci_high", "mean"]).values
    ends = ends[np.isfinite(ends)]
    if _spans_decades(ends):
        _log_axis(ax, "y", ends)


#: The margin of a bounded metric's value axis beyond its range, as a fraction of it: a rate's 0 and 1 inside
#: the frame.
_RANGE_MARGIN = 0.04


def _value_range(name: str) -> tuple[float, float | None] | None:
    """The range of metric ``name``'s values (:attr:`~wingwatch.campaign.metric_labels.MetricLabel.value_range`),
    None for an unbounded one or a metric the table does not know."""
    label = METRIC_LABELS.get(name)
    return None if label is None else label.value_range


def _bounded_y(axes: list, var: xr.DataArray, name: str) -> None:
    """One linear value axis for every panel of a bounded metric: a rate (0/1 per run, its mean a fraction) over
    [0, 1], a count per run from 0 to its largest mean or interval end (1 at least), each with a margin of
    :data:`_RANGE_MARGIN`; fitted to each panel's values, a constant 0 was drawn on -0.04..0.04 beside a
    constant 1 on 0.96..1.04, both reading alike."""
    bounds = _value_range(name)
    if bounds is None:
        return
    low, high = bounds
    if high is None:
        ends = var.sel(statistic=["mean", "ci_high"]).values
        high = max(1.0, float(ends[np.isfinite(ends)].max(initial=low)))
    margin = _RANGE_MARGIN * (high - low)
    for ax in axes:
        ax.set_ylim(low - margin, high + margin)


def write_summary_figures(results: xr.Dataset, summary: xr.Dataset, out_dir: str | Path,
                          metrics: list[str] | None = None, workers: int = 1) -> FigureFiles:
    """Per metric, its distribution over runs and its mean against each swept parameter (PNG + PDF).

    ``hist_<metric>``: a panel per agent and fault; overlaid histograms with
    common bin edges for up to :data:`MAX_HISTOGRAMS` sweep points, a box and
    strip plot per point beyond (a row each, up to :data:`MAX_BOX_ROWS`).
    ``<metric>_vs_<parameter>``: the mean and its confidence interval over
    runs, markers only for a categorical or boolean parameter, joined by
    lines along a numeric one, a series per combination of the other
    parameters' values; one scatter at the true values for a random sweep
    (or other parameters of many values), grouped by a grid parameter with
    a legend (groups that share the draws set 2.5 % of the axis apart) or
    coloured by a random one with a colour bar; not written when
    no panel has values at two of the parameter's values. A metric without
    any finite value gets no figure, and its figures are among the
    ``skipped``. For a paper study (one point without wind, one with) the
    paper's values are drawn too.

    Parameters
    ----------
    results : xarray.Dataset
        Per-run results (:func:`wingwatch.campaign.load_campaign_results`).
    summary : xarray.Dataset
        Their :func:`summarize`.
    out_dir : path
        Directory of the figure files (created).
    metrics : list of str, optional
        Only these metrics (default: all kept).
    workers : int
        Processes drawing the figures (:func:`wingwatch.plots.write_figures`).

    Returns
    -------
    wingwatch.plots.FigureFiles
        The files written, and the names of the figures not written, as every
        panel of theirs is without values, or their metric has no finite value
        in any run (:attr:`~wingwatch.plots.FigureFiles.skipped`).
    """
    from wingwatch.plots import write_figures

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    written = write_figures(summary_figure_jobs(results, summary, out_dir, metrics),
                            summary_datasets(results, summary), workers)
    written.skipped.extend(valueless_figures(results, summary, metrics))
    return written


def valueless_figures(results: xr.Dataset, summary: xr.Dataset, metrics: list[str] | None = None) -> list[str]:
    """The figures :func:`summary_figure_jobs` makes no job of as their metric has no finite value in any run
    (its ``hist_<metric>`` and a ``<metric>_vs_<parameter>`` per swept parameter), to be named as not written."""
    parameters = _varying_parameters(summary)
    return [figure for name in _metrics_with_values(results, metrics)[1]
            for figure in (f"hist_{name}", *(f"{name}_vs_{p.name}" for p in parameters))]


def _metrics_with_values(results: xr.Dataset, metrics: list[str] | None) -> tuple[list[str], list[str]]:
    """The ``metrics`` (default: all of :func:`metric_names`) with a finite value in some run of ``results``, and
    those without any: the first get figures, the second are named as not written."""
    names = metrics or metric_names(results)
    finite = {name: bool(np.any(np.isfinite(results[name].values))) for name in names}
    return [name for name in names if finite[name]], [name for name in names if not finite[name]]


def summary_datasets(results: xr.Dataset, summary: xr.Dataset) -> dict[str, xr.Dataset]:
    """The datasets of :func:`summary_figure_jobs`, by the keys its jobs draw from: the campaign's per-run
    ``results`` and their ``summary``."""
    return {"results": results, "summary": summary}


def summary_figure_jobs(results: xr.Dataset, summary: xr.Dataset, out_dir: str | Path,
                        metrics: list[str] | None = None) -> list[FigureJob]:
    """The figures of :func:`write_summary_figures` as jobs of :func:`wingwatch.plots.write_figures`, drawn from
    :func:`summary_datasets`: a ``hist_<metric>`` per metric with a finite value (:func:`plot_distribution`),
    and a ``<metric>_vs_<parameter>`` per swept parameter at two or more of whose values some panel has a
    mean (:func:`plot_versus`)."""
    from wingwatch.plots import FigureJob

    out_dir, parameters, jobs = Path(out_dir), _varying_parameters(summary), []
    for name in _metrics_with_values(results, metrics)[0]:
        jobs.append(FigureJob(plot_distribution, ("results", "summary"), out_dir, f"hist_{name}", {"name": name},
                              needs=(name,)))
        jobs += [FigureJob(plot_versus, ("results", "summary"), out_dir, f"{name}_vs_{parameter.name}",
                           {"name": name, "parameter": parameter.name}, needs=(name,))
                 for parameter in parameters if _drawable(summary[name], parameter)]
    return jobs


def plot_distribution(results: xr.Dataset, summary: xr.Dataset, name: str) -> Figure:
    """``hist_<name>``: the distribution over runs of the metric ``name`` at every sweep point, a panel per agent
    and fault (:func:`write_summary_figures`)."""
    from wingwatch.plots import style

    with style():
        return _distribution_figure(results, summary, name, _varying_parameters(summary), _paper_references(summary))


def plot_versus(results: xr.Dataset, summary: xr.Dataset, name: str, parameter: str) -> Figure:
    """``<name>_vs_<parameter>``: the mean of the metric ``name`` and its confidence interval against the swept
    ``parameter`` (:func:`write_summary_figures`)."""
    from wingwatch.plots import style

    parameters = _varying_parameters(summary)
    chosen = next(p for p in parameters if p.name == parameter)
    with style():
        return _versus_figure(summary, name, chosen, [p for p in parameters if p is not chosen],
                              _paper_references(summary), _fault_sizes(results))


# the paper's numbers ------------------------------------------------------
# PAPER_FAULT_ERROR_PCT (Fig. 16) comes from wingwatch.report, whose single-run rows quote it too.

#: Shen et al. (2021), Fig. 13: the disturbance amplitude ratio with / without wind, "up to" this.
PAPER_DISTURBANCE_RATIO = 60.99


@dataclass(frozen=True)
class _Reference:
    """A paper value drawn on a figure, at the sweep point of its case."""

    point: int
    value: float
    label: str  # with its case and value, for a distribution's legend
    source: str  # for a versus figure's legend, whose position gives the case


def _reference_key(name: str, selection: dict) -> tuple:
    return name, selection.get("agent"), selection.get("fault")


def _paper_references(summary: xr.Dataset) -> dict[tuple, list[_Reference]]:
    """The paper's values on the figures of a paper study (as for :func:`paper_campaign_rows`), else none.

    Keyed by (metric, agent, fault): F1's relative average error (Fig. 16) at
    both points, the disturbance ratio (Fig. 13) at the point with wind.
    """
    try:
        points = dict(zip((False, True), _paper_points(summary)))
    except ScenarioError:
        return {}
    references = {}
    if "agent" in summary.coords and "F1" in summary["agent"].values.tolist():
        references[("relative_mean_error_pct", "F1", "f1")] = [
            _Reference(point, PAPER_FAULT_ERROR_PCT[wind], f"{_PAPER}, Fig. 16, {'with' if wind else 'without'} "
                       f"wind: {PAPER_FAULT_ERROR_PCT[wind]:g} %", f"{_PAPER}, Fig. 16")
            for wind, point in points.items()]
    for variable in RATIO_VARIABLES.values():
        references[(variable, None, None)] = [_Reference(points[True], PAPER_DISTURBANCE_RATIO,
                                                         f"{_PAPER}, Fig. 13: up to {PAPER_DISTURBANCE_RATIO:g}",
                                                         f"{_PAPER}, Fig. 13")]
    return references


def _reference_lines(ax, references, colours: list[str]) -> None:
    """The paper's values across a distribution panel, in the colour of their sweep point."""
    for reference in references:
        ax.axvline(reference.value, color=colours[reference.point], linestyle="--", linewidth=1.1, zorder=4,
                   label=reference.label)


def _reference_marks(ax, references, x: np.ndarray) -> None:
    """The paper's values as open diamonds at their sweep points of a versus panel."""
    for reference in references:
        ax.plot([x[reference.point]], [reference.value], linestyle="none", marker="D", markersize=5,
                markerfacecolor="none", markeredgecolor="#000000", zorder=4, label=reference.source)


def _spread(summary: xr.Dataset, name: str, point: int, digits: int = 3, **cell) -> str:
    """Mean ± standard deviation of a metric at a point, with the CI of the mean, 5-95 % range and n.

    One value (a campaign of one seed, or one run with a value) has no
    spread: its standard deviation and interval are NaN, so it is written
    alone, ``0.0566 (1 seed: no spread)``; no value at all is ``n/a``.
    """
    values = summary[name].isel(point=point).sel(cell)
    s = {stat: float(values.sel(statistic=stat)) for stat in STATISTICS}
    if not s["n"]:
        return "n/a"
    g = f".{digits}g"
    if s["n"] == 1:
        return f"{s['mean']:{g}} (1 seed: no spread)"
    level = float(summary.attrs.get("confidence", 0.95))
    return (f"{s['mean']:{g}} ± {s['std']:{g}} ({level * 100:g} % CI of the mean "
            f"[{s['ci_low']:{g}}, {s['ci_high']:{g}}]; "
            f"5-95 % [{s['q05']:{g}}, {s['q95']:{g}}]; n = {int(s['n'])})")


def _paper_points(summary: xr.Dataset) -> tuple[int, int]:
    wind = summary["has_wind"].values.astype(bool)
    if wind.sum() != 1 or (~wind).sum() != 1:
        raise ScenarioError(f"paper_campaign_rows needs exactly one sweep point with wind and one without; "
                            f"the campaign has {int(wind.sum())} with and {int((~wind).sum())} without")
    return int(np.flatnonzero(~wind)[0]), int(np.flatnonzero(wind)[0])


def paper_campaign_rows(summary: xr.Dataset, agent: str = "F1", fault: str = "f1",
                        beside_single_run: bool = False, results: xr.Dataset | None = None) -> list[ComparisonRow]:
    """Rows for a comparison table: the paper's numbers against our mean, spread and CI over seeds.

    ``summary`` comes from a campaign with one point without wind and one with
    (``campaigns/paper_wind_seeds.toml``). Quantities: the F1 "maximum average
    fault estimation error" (paper: 0.26 % / 0.51 %, Fig. 16) and the
    disturbance amplitude ratio with / without wind (paper: up to 60.99, Fig. 13).

    Parameters
    ----------
    summary : xarray.Dataset
        The campaign's :func:`summarize`.
    agent, fault : str
        The fault channel of the error rows.
    beside_single_run : bool
        The rows go below the single-run rows of ``wingwatch run paper``'s
        comparison.md, whose remark on the pointwise ratio they then refer
        to; otherwise (the campaign's paper_comparison.md, which has no
        such row) they point to docs/metrics.md.
    results : xarray.Dataset, optional
        The campaign's runs (:func:`~wingwatch.campaign.store.load_campaign_results`):
        the error rows then also say how many seeds, and which, reach the
        paper's value or below (:func:`seeds_reaching`).
    """
    for name in ("relative_mean_error_pct", "relative_mean_abs_error_pct", *RATIO_VARIABLES.values()):
        if name not in summary:
            raise ScenarioError(f"the campaign summary lacks metric {name}; keep it in [metrics]")
    if agent not in summary["agent"].values.tolist():
        raise ScenarioError(f"agent {agent!r} not kept by the campaign; kept: {summary['agent'].values.tolist()}")
    still, windy = _paper_points(summary)
    cell = {"agent": agent, "fault": fault}
    rows = []
    for label, point, wind in (("no wind", still, False), ("with wind", windy, True)):
        paper = f"{PAPER_FAULT_ERROR_PCT[wind]:g} %"
        spread = ("the paper reports one simulation; our spread shows how much one draw can differ"
                  if summary["runs_ok"].values[point] > 1 else
                  "the paper reports one simulation, and so does this row (1 seed): more seeds show how much one "
                  "draw can differ")
        reaching = "" if results is None else _reaching_remark(results, point, wind, cell, beside_single_run)
        rows.append(ComparisonRow(
            f"{agent} maximum average fault estimation error, {label} (Fig. 16), over seeds", paper,
            f"{_spread(summary, 'relative_mean_error_pct', point, **cell)} % (signed mean); "
            f"{_spread(summary, 'relative_mean_abs_error_pct', point, **cell)} % (mean |e_f|)",
            "per run: 100 |mean(f - f_hat)| / max|f| and 100 mean|f - f_hat| / max|f| over t >= onset + 5 s; "
            "then mean ± standard deviation over runs, t-interval of the mean, 5 and 95 % quantiles",
            f"{spread}{reaching}"))
    ratio = "; ".join(f"{key.replace('_', ' ')}: {_spread(summary, variable, windy)}"
                      for key, variable in RATIO_VARIABLES.items())
    rows.append(ComparisonRow(
        "Disturbance amplitude ratio, with / without wind (Fig. 13), over seeds",
        f"up to {PAPER_DISTURBANCE_RATIO:g}", ratio,
        "per run: wingwatch.metrics.disturbance_ratio of the run's d against the same run's d with the wind "
        "switched off (same damage draws); then statistics over runs",
        _ratio_remark(int(summary["runs_ok"].values[windy]), beside_single_run)))
    return rows


def seeds_reaching(results: xr.Dataset, name: str, point: int, value: float, **cell) -> tuple[list[int], list[int]]:
    """The runs of ``point`` whose metric ``name`` is at most ``value``, and the runs that have a value.

    Parameters
    ----------
    results : xarray.Dataset
        A campaign's runs (:func:`~wingwatch.campaign.store.load_campaign_results`):
        a failed or missing run has NaN, and is in neither list.
    name : str
        A metric of ``results``.
    point : int
        The sweep point (by position).
    value : float
        The bound: a run reaches it with a value <= ``value``.
    **cell
        The metric's other coordinates (``agent="F1", fault="f1"``).

    Returns
    -------
    reaching, counted : list of int
        The ``run`` labels of the runs at or below ``value``, and of the runs
        with a (finite) value, in order.
    """
    values = results[name].isel(point=point).sel(cell)
    finite = np.isfinite(values.values)
    runs = values["run"].values
    return runs[finite & (values.values <= value)].tolist(), runs[finite].tolist()


#: The most runs :func:`_runs_text` names: those that reach the value, or those that do not, whichever are fewer.
RUNS_NAMED = 10


def _runs_text(reaching: list[int], counted: list[int]) -> str:
    """'2 of 100 seeds (runs 14, 74)', '99 of 100 seeds (all but run 10)', '0 of 100 seeds'.

    ``reaching`` and ``counted`` are the lists of :func:`seeds_reaching`.
    """
    text = f"{len(reaching)} of {len(counted)} seed{'' if len(counted) == 1 else 's'}"
    others = sorted(set(counted) - set(reaching))
    named, prefix = (reaching, "") if len(reaching) <= len(others) else (others, "all but ")
    if not reaching or not 0 < len(named) <= RUNS_NAMED:
        return text
    return f"{text} ({prefix}{'run' if len(named) == 1 else 'runs'} {', '.join(map(str, named))})"


def _reaching_remark(results: xr.Dataset, point: int, wind: bool, cell: dict, beside_single_run: bool) -> str:
    """How many seeds reach the paper's value or below, in either reading; with wind, why those (the wind draw)."""
    value = PAPER_FAULT_ERROR_PCT[wind]
    signed, absolute = (_runs_text(*seeds_reaching(results, name, point, value, **cell))
                        for name in ("relative_mean_error_pct", "relative_mean_abs_error_pct"))
    why = ""
    if wind:
        why = (" (those whose wind draw makes the mean of d over the window nearly 0, the bias being the DC gain "
               f"d -> e_f times that mean: {'the single-run row' if beside_single_run else 'docs/metrics.md'})")
    return f"; {signed} give ≤ {value:g} % as the signed mean{why}, {absolute} as the mean |e_f|"


def _ratio_remark(n_runs: int, beside_single_run: bool) -> str:
    """The disturbance ratio row's remark: the runs, and where the pointwise ratio's 5 % floor is explained."""
    where = (", see the single-run row" if beside_single_run else ": it is taken only where |d| without wind "
             "exceeds 5 % of its peak, since it grows without bound near the zero crossings of d (docs/metrics.md)")
    return f"{n_runs} run{'' if n_runs == 1 else 's'}; the pointwise ratio depends on the 5 % floor{where}"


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
