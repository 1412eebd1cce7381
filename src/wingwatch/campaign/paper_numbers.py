"""The paper's numbers (Shen et al. 2021) against a campaign's statistics over seeds.

A paper study is a campaign of one sweep point without wind and one with
(``campaigns/paper_wind_seeds.toml``). :func:`paper_campaign_rows` makes the
rows of its comparison table (the campaign's paper_comparison.md, or rows
below the single-run ones of ``wingwatch run paper``'s comparison.md); the
summary figures draw the paper's values given here, each at the sweep point
of its case.

Apart from the statistics (:mod:`~wingwatch.campaign.seed_statistics`), which
hold for any campaign, and from the figures
(:mod:`~wingwatch.campaign.summary_figures`), which draw these values but do
not hold them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from wingwatch.campaign.batch import RATIO_VARIABLES
from wingwatch.campaign.metric_labels import STATISTICS
from wingwatch.errors import ScenarioError
# PAPER_FAULT_ERROR_PCT (Fig. 16) comes from wingwatch.report, whose single-run rows quote it too.
from wingwatch.report import PAPER_FAULT_ERROR_PCT, ComparisonRow

__all__ = ["paper_campaign_rows", "seeds_reaching", "PAPER_FAULT_ERROR_PCT", "PAPER_DISTURBANCE_RATIO", "RUNS_NAMED",
           "paper_references", "reference_key", "spread_text"]

_PAPER = "Shen et al. (2021)"

#: Shen et al. (2021), Fig. 13: the disturbance amplitude ratio with / without wind, "up to" this.
PAPER_DISTURBANCE_RATIO = 60.99


@dataclass(frozen=True)
class _Reference:
    """A paper value drawn on a figure, at the sweep point of its case."""

    point: int
    value: float
    label: str  # with its case and value, for a distribution's legend
    source: str  # for a versus figure's legend, whose position gives the case


def reference_key(name: str, selection: dict) -> tuple:
    """The key of :func:`paper_references` for metric ``name`` in a panel's ``selection``: (metric, agent, fault)."""
    return name, selection.get("agent"), selection.get("fault")


def paper_references(summary: xr.Dataset) -> dict[tuple, list[_Reference]]:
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


def spread_text(summary: xr.Dataset, name: str, point: int, digits: int = 3, **cell) -> str:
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
        The campaign's :func:`~wingwatch.campaign.seed_statistics.summarize`.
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
            f"{spread_text(summary, 'relative_mean_error_pct', point, **cell)} % (signed mean); "
            f"{spread_text(summary, 'relative_mean_abs_error_pct', point, **cell)} % (mean |e_f|)",
            "per run: 100 |mean(f - f_hat)| / max|f| and 100 mean|f - f_hat| / max|f| over t >= onset + 5 s; "
            "then mean ± standard deviation over runs, t-interval of the mean, 5 and 95 % quantiles",
            f"{spread}{reaching}"))
    ratio = "; ".join(f"{key.replace('_', ' ')}: {spread_text(summary, variable, windy)}"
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
