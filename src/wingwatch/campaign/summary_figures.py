"""The campaign summary's figures: each metric's distribution over runs, and its mean against each swept parameter.

``hist_<metric>`` draws the runs of every sweep point (overlaid histograms,
or a box and strip plot per point), ``<metric>_vs_<parameter>`` the mean
and its confidence interval (a series per combination of the other
parameters, or one scatter); a panel per agent and fault either way, with
notes on the points without a value and on relative errors above 100 %.
:func:`summary_figure_jobs` makes them jobs of
:func:`wingwatch.plots.write_figures`, drawn in worker processes.

The statistics they draw (:mod:`~wingwatch.campaign.seed_statistics`) and
the paper's values (:mod:`~wingwatch.campaign.paper_numbers`) are kept
apart, as they hold for the table and files without any figure; so are the
sweep as the figures read it (:mod:`~wingwatch.campaign.summary_sweep`) and
their geometry, text and tick helpers
(:mod:`~wingwatch.campaign.summary_layout`), so that this module reads as
what the figures draw.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr

from wingwatch.campaign.metric_labels import METRIC_LABELS
from wingwatch.campaign.paper_numbers import paper_references, reference_key
from wingwatch.campaign.seed_statistics import (FAULT_SIZES, metric_names, relative_error_note, relative_error_reason,
                                                undefined_reason)
from wingwatch.campaign.store import STATUS_OK
from wingwatch.campaign.summary_layout import (COLUMN_WIDTH, LABEL_MARGIN, NOTE_FONT_SIZE, add_note, empty_panel,
                                               finish_layout, fitting_linear_locator, needed_figure_width, page_width,
                                               panel_columns, panel_layout, panel_row_height, report_panel_data,
                                               set_log_axis, spans_decades, text_width, tick_font_size,
                                               width_for_panels, wrapped_lines)
from wingwatch.campaign.summary_sweep import (GROUP_MARKERS, SweptParameter, agents_left_out_note, grouping_parameter,
                                              panel_cells, point_colours, point_labels, rounded_values, series_colour,
                                              varying_parameters)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from wingwatch.plots import FigureFiles, FigureJob

__all__ = ["write_summary_figures", "summary_figure_jobs", "valueless_figures", "summary_datasets",
           "plot_distribution", "plot_versus", "metric_label", "CLIPPED_NOTE", "MAX_HISTOGRAMS", "MAX_BOX_ROWS",
           "MAX_TICK_CHARACTERS", "SHADE_MAP", "metric_title", "clipped_interval_note", "shared_bin_edges",
           "parameter_positions", "dodged_positions", "group_step", "VersusSweep"]

#: Most sweep points drawn as overlaid histograms; beyond, a box and strip plot per point.
MAX_HISTOGRAMS = 3

#: Most box rows of a distribution panel (the first sweep points; the title says how many are left out):
#: the panel grows by a row's height per point up to them (40 rows: 7.2 in).
MAX_BOX_ROWS = 40
_BOX_ROW, _BOX_MARGIN = 0.16, 0.8  # in: a box row (8 pt labels, 0.05 in apart), a box panel's title and x axis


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


def metric_title(name: str, before: str = "", after: str = "") -> str:
    """A figure title around the metric's description; e_f is defined where the axis label uses it."""
    description, label, _ = _metric_text(name)
    title = f"{before}{description}{after}"
    return title[0].upper() + title[1:] + (r", $e_f=f-\hat{f}$" if "e_f" in label else "")


def _caption(summary: xr.Dataset, statistic: str = "") -> str:
    """A figure's provenance: campaign, runs per point (``1 run``, ``4 runs``, ``3-4 runs``), statistic."""
    runs = summary["runs_ok"].values
    low, high = int(runs.min()), int(runs.max())
    counted = f"{low} run{'' if low == 1 else 's'}" if low == high else f"{low}-{high} runs"
    return f"{summary.attrs.get('campaign', 'campaign')}, {counted} per point" + (f"; {statistic}" if statistic else "")


#: The versus figures' note on a metric whose interval
#: :func:`~wingwatch.campaign.seed_statistics.run_statistics` clipped somewhere.
CLIPPED_NOTE = "intervals clipped to the values a mean can take (0 and up; a fraction at most 1)"


def clipped_interval_note(statistics: xr.DataArray) -> list[str]:
    """[:data:`CLIPPED_NOTE`] when some interval of a metric's ``statistics`` (a panel's, or all) was clipped
    (:func:`~wingwatch.campaign.seed_statistics.run_statistics`): one of its ends lies closer to the mean than the
    other; else []."""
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
        kinds.setdefault(relative_error_reason(*_size_medians(sizes, [point])), []).append(point)
    return [relative_error_note(*_size_medians(sizes, points)) for points in kinds.values()]


def shared_bin_edges(samples: list[np.ndarray], log: bool) -> np.ndarray:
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

    report_panel_data(ax, any(values.size for values in samples))
    edges = shared_bin_edges(samples, log)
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

    report_panel_data(ax, any(values.size for values in samples))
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
                    fontsize=NOTE_FONT_SIZE, color="#555555")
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
        return (figure_width - self.label_width - LABEL_MARGIN) / self.columns


def _box_rows(parameters: list[SweptParameter], n_points: int, kept: int, n_panels: int) -> _BoxRows:
    """Row labels that leave every panel ``_MIN_PANEL_WIDTH`` of data in a page: the point labels
    (``static max = [-2.5, 2.5] m/s, $\\mu$ = 0.468``) where they do; else the values alone
    (``[-2.5, 2.5]; 0.468``) under a header naming them (``static max (m/s); fault-estimation scale $\\mu$``),
    in one column of panels if two or three still leave less.

    (Three parameters' labels, 4.5 in, left two panels 0.5-1 in of a 7 in page: the x labels ran together.)
    """
    size, columns = tick_font_size("y"), panel_columns(n_panels)
    labels = point_labels(parameters, n_points)[:kept]
    width = text_width(labels, size)
    if needed_figure_width(width, columns) <= page_width() or not parameters:
        return _BoxRows(labels, "", columns, width)
    values = [rounded_values(p.values) for p in parameters]
    labels = ["; ".join(p.axis.tick(v[k]) for p, v in zip(parameters, values)) for k in range(kept)]
    names = [p.axis.axis_label() for p in parameters]
    width = max(text_width(labels, size), text_width(names, size))
    if needed_figure_width(width, columns) > page_width():
        columns = 1
    return _BoxRows(labels, "\n".join(wrapped_lines("; ".join(names), width, size, separator="; ")), columns, width)


def _row_header(ax, header: str) -> None:
    """The names of the row labels' values, above them (right-aligned to the panel's left edge)."""
    from matplotlib.transforms import offset_copy

    ax.set_ylabel(header, rotation=0, ha="right", va="bottom", fontsize=tick_font_size("y"))
    ax.yaxis.set_label_coords(0.0, 1.0, transform=offset_copy(ax.transAxes, ax.get_figure(), x=-3.5, y=3.0,
                                                                units="points"))


def _row_order(parameters: list[SweptParameter], n_points: int) -> list[int]:
    """The sweep points in the order a distribution lists them: grouped by the grid's values (in the order they
    first come), the draws of the random axes sorted by value within each group.

    A campaign's points come in draw order (2.02, 2.9, 1.29), which rows of
    a distribution read as a sequence; without a random axis, the points' own order.

    Examples
    --------
    >>> from wingwatch.campaign.metric_labels import sweep_axis
    >>> grid = SweptParameter("wind", sweep_axis("wind", "disturbances.wind.enabled"), [False] * 3 + [True] * 3)
    >>> drawn = SweptParameter("amp", sweep_axis("amp", "faults[1].amplitude"), [2.02, 2.9, 1.29] * 2, random=True)
    >>> _row_order([drawn, grid], 6)
    [2, 0, 1, 5, 3, 4]
    """
    drawn = [p for p in parameters if p.random and not p.categorical]
    if not drawn:
        return list(range(n_points))
    keys = [json.dumps([p.values[k] for p in parameters if p not in drawn]) for k in range(n_points)]
    rank = {key: position for position, key in enumerate(dict.fromkeys(keys))}
    return sorted(range(n_points), key=lambda k: (rank[keys[k]], *(float(p.values[k]) for p in drawn)))


def _in_row_order(results: xr.Dataset, summary: xr.Dataset, parameters: list[SweptParameter], references: dict):
    """``results``, ``summary``, ``parameters`` and the ``references``' points in :func:`_row_order`."""
    order = _row_order(parameters, results.sizes["point"])
    if order == sorted(order):
        return results, summary, parameters, references
    position = {point: k for k, point in enumerate(order)}
    return (results.isel(point=order), summary.isel(point=order),
            [replace(p, values=[p.values[k] for k in order]) for p in parameters],
            {key: [replace(r, point=position[r.point]) for r in refs] for key, refs in references.items()})


def _distribution_figure(results: xr.Dataset, summary: xr.Dataset, name: str, parameters: list[SweptParameter],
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
    labels = point_labels(parameters, n_points)[:kept]
    colours = point_colours(parameters, n_points, boxes, summary)[:kept]
    cells = panel_cells(var)
    shown = sum(len(references.get(reference_key(name, selection), ())) for _, selection in cells)
    rows = _BoxRows(labels, "", panel_columns(len(cells)), 0.0)
    if boxes:
        rows = _box_rows(parameters, n_points, kept, len(cells))
        labels = rows.labels
    size = {"share_y": True, "panel_height": max(panel_row_height(), kept * _BOX_ROW + _BOX_MARGIN),
            "width": width_for_panels(len(cells), rows.label_width, rows.columns),
            "columns": rows.columns} if boxes else {}
    layout = panel_layout(len(cells), (0 if boxes or len(labels) == 1 else len(labels)) + shown, **size)
    data_width = rows.data_width(layout.figure.get_figwidth()) if boxes else None
    for ax, (title, selection) in zip(layout.axes, cells):
        if rows.header and ax.get_subplotspec().is_first_col():
            _row_header(ax, rows.header)
        cell = var.sel(selection).transpose("point", "run").values
        samples = [row[np.isfinite(row)] for row in cell]
        reasons = _point_reasons(name, summary, [s.size > 0 for s in samples])
        ax.set_title(title)
        if not any(s.size for s in samples):
            empty_panel(ax, "\n".join(_missing_text(_by_reason(reasons, labels), everywhere=True)), keep_y=boxes)
            continue
        values = np.concatenate(samples)
        log = spans_decades(values)
        if boxes:
            _boxes(ax, samples, labels, colours, reasons)
        else:
            _histograms(ax, samples, labels, colours, log)
        _reference_lines(ax, references.get(reference_key(name, selection), ()), colours)
        if log:
            set_log_axis(ax, "x", values)
        else:
            ax.xaxis.set_major_locator(fitting_linear_locator(tick_font_size("x")))
        ax.set_xlabel(metric_label(name))
        cell_sizes = None if sizes is None else sizes.sel(selection)
        add_note(ax, ([] if boxes else _missing_text(_by_reason(reasons, labels), everywhere=False))
              + _large_relative_note(name, [np.median(s) if s.size else np.nan for s in samples], cell_sizes),
              width=data_width)
    left_out = f" (the first {kept} of {n_points} sweep points)" if kept < n_points else ""
    return finish_layout(layout,
                         metric_title(name, before="distribution of the ") + agents_left_out_note(var) + left_out,
                         _caption(summary))


#: Longest tick text of a categorical sweep axis; longer values (matrices) are ticked "value 1", "value 2", ...
MAX_TICK_CHARACTERS = 24


def parameter_positions(parameter: SweptParameter) -> tuple[np.ndarray, list[str]]:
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


def _log_base(parameter: SweptParameter) -> int | None:
    """The logarithm base of a numeric parameter's axis: the SweepAxis's, 10 over two decades, else None."""
    if parameter.categorical:
        return None
    values = np.asarray(parameter.values, dtype=float)
    return parameter.axis.log_base or (10 if spans_decades(values, decades=2) else None)


def dodged_positions(u: np.ndarray, group: int, n_groups: int, base: int | None, step: float) -> np.ndarray:
    """Data x of axis coordinates ``u``, shifted sideways per group so that equal series stay visible:
    ``step`` (axis coordinates, :func:`group_step`) between neighbouring groups, centred on the true x."""
    shifted = u + (group - (n_groups - 1) / 2) * step
    return base ** shifted if base else shifted


def group_step(sweep: VersusSweep, parameter: SweptParameter) -> float:
    """The sideways step between neighbouring groups of a versus figure, a fraction of the span of the axis
    coordinates (:func:`parameter_positions`); 0 where the points are drawn at their true x.

    Groups are set apart only where two points share an x (equal series, or
    random draws crossed with a grid axis: each draw once per grid value, the
    groups' error bars on top of each other): a randomly sampled parameter
    alone gives every point its own, and shifting them drew points visibly
    off their values. A grouped scatter's step is at most 2.5 % of the axis;
    series' a fraction of the closest values' spacing (a category's width
    along a categorical axis). A coloured scatter is never shifted.
    """
    u = parameter_positions(parameter)[0]
    distinct = np.unique(u)
    if len(sweep.groups) < 2 or distinct.size == u.size or sweep.shade is not None \
            or (sweep.scatter and parameter.categorical):
        return 0.0
    if sweep.scatter:
        return min(0.025, 0.1 / len(sweep.groups))
    spacing = float(np.diff(distinct).min()) if distinct.size > 1 else 1.0
    return min(0.08, 0.5 / len(sweep.groups)) * spacing / (float(np.ptp(u)) or 1.0)


def _shift_note(step: float, parameter: SweptParameter) -> str:
    """The caption's note that the groups are drawn off their true x (:func:`group_step`), along a numeric axis:
    along a categorical one, markers side by side at their category are read as such."""
    return f"; groups {100 * step:.2g} % of the x axis apart" if step and not parameter.categorical else ""


def _groups(others: list[SweptParameter], n_points: int) -> dict[str, list[int]]:
    """The points of each combination of the other parameters' values (one line or marker series each)."""
    groups: dict[str, list[int]] = {}
    for point in range(n_points):
        groups.setdefault(", ".join(o.axis.describe(o.values[point]) for o in others), []).append(point)
    return groups


def _drawable(var: xr.DataArray, parameter: SweptParameter) -> bool:
    """Some panel has a mean at two or more values of the parameter (else the figure shows nothing)."""
    means = var.sel(statistic="mean")
    keys = np.array([json.dumps(v) for v in parameter.values])
    for _, selection in panel_cells(var):
        finite = np.isfinite(means.sel(selection).values)
        if np.unique(keys[finite]).size > 1:
            return True
    return False


@dataclass(frozen=True)
class VersusSweep:
    """How a versus figure tells its points apart: a series per group, or, for a random sweep (or other
    parameters of many values), one scatter at the true x, grouped by ``groups`` or coloured by ``shade``."""

    groups: dict[str, list[int]]
    scatter: bool = False
    shade: SweptParameter | None = None  # coloured by this parameter's value, with a colour bar

    def norm(self):
        """The colour scale of ``shade``: logarithmic where its axis would be."""
        from matplotlib.colors import LogNorm, Normalize

        values = np.asarray(self.shade.values, dtype=float)
        return (LogNorm if _log_base(self.shade) else Normalize)(values.min(), values.max())


#: Colour map of the points of a random sweep by a parameter's value (perceptually uniform, colour-blind safe).
SHADE_MAP = "viridis"


def _sweep(others: list[SweptParameter], n_points: int) -> VersusSweep:
    """A series per combination of the other parameters' values while they are few (up to ``len(GROUP_MARKERS)``)
    and hold several points each; else one scatter, grouped by a grid parameter (:func:`grouping_parameter`) or
    coloured by the first numeric other parameter (the draws of a random one)."""
    groups = _groups(others, n_points)
    if len(groups) <= len(GROUP_MARKERS) and (len(groups) == 1 or max(map(len, groups.values())) > 1):
        return VersusSweep(groups)
    grouping = grouping_parameter(others, n_points)
    if grouping is not None:
        return VersusSweep(_groups([grouping], n_points), scatter=True)
    return VersusSweep(_groups([], n_points), scatter=True, shade=next((o for o in others if not o.categorical), None))


def _versus_figure(summary: xr.Dataset, name: str, parameter: SweptParameter, others: list[SweptParameter],
                   references: dict, sizes: xr.Dataset | None = None) -> Figure:
    """<metric>_vs_<parameter>: mean and CI of the metric against one parameter, a series per other values
    (or one scatter, :func:`_sweep`); of a parameter at two or more of whose values some panel has values
    (:func:`_drawable`).
    """
    var = summary[name]
    sweep = _sweep(others, summary.sizes["point"])
    cells = panel_cells(var)
    shown = any(references.get(reference_key(name, selection)) for _, selection in cells)
    caption = _caption(summary, _statistic(summary, name) + _shift_note(group_step(sweep, parameter), parameter))
    title, width = _versus_title(name, parameter, var, len(cells), caption)
    layout = panel_layout(len(cells), (len(sweep.groups) if 1 < len(sweep.groups) <= len(GROUP_MARKERS) else 0) + shown,
                     width=width)
    shaded = None
    for ax, (panel, selection) in zip(layout.axes, cells):
        ax.set_title(panel)
        shaded = _versus_panel(ax, summary, name, selection, parameter, sweep,
                               references.get(reference_key(name, selection), ()),
                               None if sizes is None else sizes.sel(selection)) or shaded
    _bounded_y(layout.axes, var, name)
    if shaded is not None:
        layout.figure.colorbar(shaded, ax=layout.axes, label=sweep.shade.axis.axis_label(), aspect=30, pad=0.02)
    return finish_layout(layout, title, caption)


def _versus_title(name: str, parameter: SweptParameter, var: xr.DataArray, n_panels: int,
                  caption: str) -> tuple[str, float]:
    """Title and width of a versus figure, the title in two lines at most: "<metric> against <parameter>",
    a one-panel figure widened up to 1.5 columns for it; else without "against ..." (the x axis names the
    parameter) in the narrowest figure that holds it."""
    from wingwatch.plots import title_characters
    from wingwatch.plots.finishing import figure_title_text

    note = agents_left_out_note(var)
    narrowest = width_for_panels(n_panels)
    for title, widest in ((metric_title(name, after=f" against {parameter.axis.label}") + note,
                           min(page_width(), max(narrowest, 1.5 * COLUMN_WIDTH))),
                          (metric_title(name) + note, page_width())):
        for width in np.arange(narrowest, widest + 0.01, 0.25):
            if figure_title_text(title, caption, title_characters(width)).count("\n") < 2:
                return title, float(width)
    return title, float(widest)


def _versus_panel(ax, summary: xr.Dataset, name: str, selection: dict, parameter: SweptParameter, sweep: VersusSweep,
                  references, sizes: xr.Dataset | None = None):
    """One agent/fault panel of a versus figure: a series per group (or the scatter), the paper's values,
    notes (points without a value, a relative error above 100 %: ``sizes``, the runs' fault sizes). Returns the
    scatter coloured by ``sweep.shade`` (for the colour bar), if drawn."""
    cell = summary[name].sel(selection)
    mean = cell.sel(statistic="mean").values
    if not np.isfinite(mean).any():
        reasons = _by_reason(_point_reasons(name, summary, [False] * mean.size),
                             point_labels(varying_parameters(summary), mean.size))
        empty_panel(ax, "\n".join(_missing_text(reasons, everywhere=True)))
        return None
    u, ticks = parameter_positions(parameter)
    base = _log_base(parameter)
    step = group_step(sweep, parameter) * (float(np.ptp(u)) or 1.0)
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
                x[drawn] = dodged_positions(u[drawn], g, len(sweep.groups), base, step)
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
                _series(ax, cell, drawn, dodged_positions(u[drawn], g, len(sweep.groups), base, step), g,
                        "-" if not parameter.categorical and len(drawn) > 1 else "none", key or "campaign mean",
                        single=len(sweep.groups) == 1)
        notes = _missing_text(_by_reason(absent, list(sweep.groups)), everywhere=False)
        named = np.zeros(mean.size, dtype=bool)  # the points of the groups named as without any value
        for reason, points in zip(absent, sweep.groups.values()):
            named[points] = reason is not None
        notes += _missing_count(name, summary, np.isfinite(mean) | named)  # the others, counted
    notes += _large_relative_note(name, cell.sel(statistic="q50").values, sizes) + clipped_interval_note(cell)
    _reference_marks(ax, references, base ** u if base else u)
    _parameter_axis(ax, parameter, ticks, base)
    ax.set_ylabel(metric_label(name))
    _scale_y(ax, cell)
    add_note(ax, notes)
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
    report_panel_data(ax, bool(points))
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
    report_panel_data(ax, bool(points))
    mean = cell.sel(statistic="mean").values[points]
    low, high = (cell.sel(statistic=s).values[points] for s in ("ci_low", "ci_high"))
    ax.errorbar(x, mean, yerr=np.vstack([mean - low, high - mean]),
                color="#000000" if single else series_colour(group), marker=GROUP_MARKERS[group % len(GROUP_MARKERS)],
                markersize=5 if open_markers else 4, linestyle=linestyle, linewidth=0.9, elinewidth=0.9, capsize=2.5,
                label=label,
                **({"markerfacecolor": "none", "markeredgewidth": 1.0} if open_markers else {}))


def _parameter_axis(ax, parameter: SweptParameter, ticks: list[str], base: int | None) -> None:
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
    if spans_decades(ends):
        set_log_axis(ax, "y", ends)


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
        Their :func:`~wingwatch.campaign.seed_statistics.summarize`.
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
    parameters = varying_parameters(summary)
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

    out_dir, parameters, jobs = Path(out_dir), varying_parameters(summary), []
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
        return _distribution_figure(results, summary, name, varying_parameters(summary), paper_references(summary))


def plot_versus(results: xr.Dataset, summary: xr.Dataset, name: str, parameter: str) -> Figure:
    """``<name>_vs_<parameter>``: the mean of the metric ``name`` and its confidence interval against the swept
    ``parameter`` (:func:`write_summary_figures`)."""
    from wingwatch.plots import style

    parameters = varying_parameters(summary)
    chosen = next(p for p in parameters if p.name == parameter)
    with style():
        return _versus_figure(summary, name, chosen, [p for p in parameters if p is not chosen],
                              paper_references(summary), _fault_sizes(results))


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
