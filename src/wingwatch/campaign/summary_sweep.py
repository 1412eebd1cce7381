"""The sweep as the campaign summary figures show it: the parameters that vary and the panels' cells.

A :class:`SweptParameter` is a swept parameter with more than one value: its
values per sweep point (decoded from the coordinates of the results), its
axis (:class:`~wingwatch.campaign.metric_labels.SweepAxis`) and whether it
is drawn at random or a grid's. From them come each point's legend label,
its colour (and the grid parameter that groups the points), and the
agent/fault cells that get a panel. Both kinds of figure
(:mod:`~wingwatch.campaign.summary_figures`) read the sweep this way; it is
kept apart from them as it draws nothing.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass

import numpy as np
import xarray as xr

from wingwatch.campaign.metric_labels import SweepAxis, sweep_axis
from wingwatch.campaign.seed_statistics import sweep_coordinates
from wingwatch.errors import ScenarioError

__all__ = ["GROUP_MARKERS", "SweptParameter", "varying_parameters", "point_labels", "rounded_values", "panel_agents",
           "agents_left_out_note", "panel_cells", "point_colours", "grouping_parameter", "series_colour"]

#: The markers of the groups of points, in order: the most groups a figure tells apart (:func:`grouping_parameter`).
GROUP_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


@dataclass(frozen=True)
class SweptParameter:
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


def varying_parameters(summary: xr.Dataset) -> list[SweptParameter]:
    """The swept parameters with more than one value (fixed overrides left out)."""
    parameters = []
    for c in sweep_coordinates(summary):
        if len(set(map(str, summary[c].values))) > 1:
            values = _decoded(summary[c].values, summary[c].attrs.get("encoding"))
            parameters.append(SweptParameter(c, sweep_axis(c, str(summary[c].attrs.get("path", c))), values,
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


def point_labels(parameters: list[SweptParameter], n_points: int) -> list[str]:
    """Legend text of every sweep point: ``star graph, 16 UAVs``; a parameter's numbers (a random one's draws:
    0.326738) to 3 significant digits (0.327), or more where they would read the same, so that the labels of a
    random sweep's box rows stay readable (summary.csv has the values)."""
    if not parameters:
        return ["all runs"] * n_points
    values = [rounded_values(p.values) for p in parameters]
    return [", ".join(p.axis.describe(v[k]) for p, v in zip(parameters, values)) for k in range(n_points)]


def rounded_values(values: list) -> list:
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


def panel_agents(var: xr.DataArray) -> list:
    """The agents given panels: in formation order (as a campaign's results list them; those written by hand
    may sort them as text, F10 before F2), the first ``MAX_AGENT_PANELS`` of them."""
    from wingwatch.plots import MAX_AGENT_PANELS

    return sorted(var["agent"].values.tolist(), key=lambda a: _formation_order(str(a)))[:MAX_AGENT_PANELS]


def agents_left_out_note(var: xr.DataArray) -> str:
    """What the title says when some agents get no panel ("" when all do)."""
    from wingwatch.plots import MAX_AGENT_PANELS

    if "agent" not in var.dims or var.sizes["agent"] <= MAX_AGENT_PANELS:
        return ""
    return f" ({MAX_AGENT_PANELS} of {var.sizes['agent']} UAVs; choose them with [metrics] agents)"


def panel_cells(var: xr.DataArray) -> list[tuple[str, dict]]:
    """(panel title, selection) of each agent/fault cell of a metric variable (agents: :func:`panel_agents`)."""
    from wingwatch.plots import agent_title

    extra = [d for d in var.dims if d not in ("point", "run", "statistic")]
    cells = []
    values = [panel_agents(var) if d == "agent" else var[d].values.tolist() for d in extra]
    for combo in itertools.product(*values):
        selection = dict(zip(extra, combo))
        parts = [agent_title(str(v)) if d == "agent" else f"{d} {v}" for d, v in selection.items()
                 if d == "agent" or var.sizes[d] > 1]
        cells.append((", ".join(parts), selection))
    return cells


def point_colours(parameters: list[SweptParameter], n_points: int, boxes: bool, summary: xr.Dataset | None = None
                   ) -> list[str]:
    """A colour per sweep point: its own as a histogram; as a box, that of its :func:`grouping_parameter`'s value.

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
        return [series_colour(k) for k in range(n_points)]
    grouping = grouping_parameter(parameters, n_points)
    if grouping is None:
        return [series_colour(0)] * n_points
    keys = [json.dumps(v) for v in grouping.values]
    order = list(dict.fromkeys(keys))
    return [series_colour(order.index(key)) for key in keys]


def grouping_parameter(parameters: list[SweptParameter], n_points: int) -> SweptParameter | None:
    """The first parameter that groups the points: 2 to ``len(GROUP_MARKERS)`` values, shared by several points
    (a grid axis crossed with others, not a single grid axis nor a randomly sampled one, even one whose draws
    repeat: integers); None without one."""
    for parameter in parameters:
        distinct = len({json.dumps(v) for v in parameter.values})
        if not parameter.random and 1 < distinct <= len(GROUP_MARKERS) and distinct < n_points:
            return parameter
    return None


def series_colour(k: int) -> str:
    """Colour of sweep point or series ``k``: the project's colour-blind-safe series palette, in order."""
    from wingwatch.plots.appearance import SERIES_COLOURS

    return SERIES_COLOURS[k % len(SERIES_COLOURS)]
