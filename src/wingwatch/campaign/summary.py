"""Statistics of a campaign over its runs (seeds), per sweep point; tables, figures, paper rows.

For every kept metric and sweep point, over the runs that succeeded and gave
a finite value (``n`` of them; a convergence time is NaN when the estimate
never settles, and such runs are not counted):

- ``mean`` and ``std`` (sample standard deviation, ddof = 1);
- ``q05``, ``q50``, ``q95``: empirical quantiles (linear interpolation, numpy's default);
- ``ci95_low``, ``ci95_high``: the 95 % confidence interval of the mean,
  mean -/+ t_{0.975, n-1} std / sqrt(n) (Student t; it assumes roughly
  normal means, which holds for the sample sizes of a campaign by the
  central limit theorem).
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np
import xarray as xr
from scipy import stats

from wingwatch.campaign.batch import RATIO_VARIABLES
from wingwatch.campaign.store import STATUS_FAILED, STATUS_MISSING, STATUS_OK
from wingwatch.errors import ScenarioError
from wingwatch.report import ComparisonRow

__all__ = ["summarize", "summary_rows", "render_summary_table", "write_summary", "write_summary_figures",
           "paper_campaign_rows", "metric_names", "STATISTICS"]

STATISTICS = ("n", "mean", "std", "q05", "q50", "q95", "ci95_low", "ci95_high")
_NOT_METRICS = ("status", "error_type", "error_message")


def metric_names(results: xr.Dataset) -> list[str]:
    """The per-run metric variables of a campaign results Dataset."""
    return [name for name, var in results.data_vars.items()
            if name not in _NOT_METRICS and not name.startswith("traj_") and var.dims[:2] == ("point", "run")]


def _statistics(values: np.ndarray, confidence: float) -> np.ndarray:
    """Statistics over axis 1 (runs) of ``values`` (NaN = excluded); statistic last."""
    finite = np.isfinite(values)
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
    return np.stack([n.astype(float), mean, std, *quantiles, mean - half, mean + half], axis=-1)


def summarize(results: xr.Dataset, confidence: float = 0.95) -> xr.Dataset:
    """Per-point statistics of every metric of ``results`` (from :func:`load_campaign_results`).

    Returns a Dataset with one variable per metric, dims (point, ..., statistic),
    and ``runs_ok``, ``runs_failed``, ``runs_missing`` per point. Warns
    (:class:`RuntimeWarning`) when the runs were computed by more than one
    wingwatch (a campaign resumed with other code).
    """
    if not 0 < confidence < 1:
        raise ScenarioError(f"confidence must be in (0, 1), got {confidence}")
    versions = results.attrs.get("batch_wingwatch_versions", "")
    if "," in versions:
        warnings.warn(f"the runs were computed by wingwatch {versions} (the campaign was resumed with another "
                      "version); each batch file's attribute wingwatch_version says which", RuntimeWarning,
                      stacklevel=2)
    ok = results["status"] == STATUS_OK
    out = {}
    for name in metric_names(results):
        var = results[name].where(ok)
        table = _statistics(var.values, confidence)
        dims = ("point",) + var.dims[2:] + ("statistic",)
        out[name] = (dims, table, dict(var.attrs))
    counts = {f"runs_{label}": ("point", (results["status"] == code).sum("run").values)
              for label, code in (("ok", STATUS_OK), ("failed", STATUS_FAILED), ("missing", STATUS_MISSING))}
    coords = {name: coord for name, coord in results.coords.items() if "run" not in coord.dims}
    summary = xr.Dataset({**out, **counts}, coords={**coords, "statistic": list(STATISTICS)})
    summary.attrs = {**results.attrs, "confidence": confidence}
    return summary


def summary_rows(summary: xr.Dataset) -> list[dict]:
    """The summary as flat rows (point, agent, fault, metric, statistics...)."""
    rows = []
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
                       "agent": str(cell["agent"].values) if "agent" in extra else "",
                       "fault": str(cell["fault"].values) if "fault" in extra else "", "metric": name}
                row.update({s: float(v) for s, v in zip(STATISTICS, cell.values)})
                rows.append(row)
    return rows


def write_summary(summary: xr.Dataset, out_dir: str | Path) -> list[Path]:
    """Write summary.nc and summary.csv (one row per point, agent, fault and metric) to ``out_dir``."""
    from wingwatch.results import write_results

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [write_results(summary, out_dir / "summary.nc")]
    rows = summary_rows(summary)
    tmp = out_dir / "summary.csv.partial"
    with tmp.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]) if rows else ["point"])
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(out_dir / "summary.csv")
    return paths + [out_dir / "summary.csv"]


# figures ---------------------------------------------------------------
def _cells(var: xr.DataArray) -> list[tuple[str, dict]]:
    """(title, selection) of each agent/fault cell of a metric variable."""
    extra = [d for d in var.dims if d not in ("point", "run", "statistic")]
    if not extra:
        return [("", {})]
    grids = [var[d].values.tolist() for d in extra]
    cells = []
    for combo in np.array(np.meshgrid(*grids, indexing="ij"), dtype=object).reshape(len(extra), -1).T:
        selection = dict(zip(extra, combo))
        cells.append((", ".join(str(v) for v in combo), selection))
    return cells


def _figure(n_cells: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(2, n_cells)
    rows = -(-n_cells // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.flat[n_cells:]:
        ax.set_visible(False)
    return fig, axes.flat


def _save(fig, path: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    from wingwatch.plots import save_figure

    fig.tight_layout()
    written = save_figure(fig, path.parent, path.name, dpi=130)
    plt.close(fig)
    return written


def _label(name: str) -> str:
    units = {"pct": "%", "time": "s"}
    unit = next((u for key, u in units.items() if name.endswith(key)), "")
    return name.replace("_", " ") + (f" [{unit}]" if unit else "")


def _histograms(results: xr.Dataset, name: str, out_dir: Path) -> list[Path]:
    var = results[name].where(results["status"] == STATUS_OK)
    cells = _cells(var)
    fig, axes = _figure(len(cells))
    for ax, (title, selection) in zip(axes, cells):
        cell = var.sel(selection)
        for point in range(results.sizes["point"]):
            values = cell.isel(point=point).values
            values = values[np.isfinite(values)]
            if values.size:
                ax.hist(values, bins=min(40, max(5, values.size // 10)), alpha=0.55,
                        label=str(results["point_label"].values[point]))
        ax.set_xlabel(_label(name))
        ax.set_ylabel("runs")
        ax.set_title(title)
        if results.sizes["point"] <= 8 and ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    return _save(fig, out_dir / f"hist_{name}")


def _axis_values(summary: xr.Dataset, parameter: str) -> tuple[np.ndarray, list[str] | None]:
    values = summary[parameter].values
    if values.dtype.kind in "iuf":
        return values.astype(float), None
    labels = list(dict.fromkeys(str(v) for v in values))
    return np.array([labels.index(str(v)) for v in values], dtype=float), labels


def _versus(summary: xr.Dataset, name: str, parameter: str, others: list[str], out_dir: Path) -> list[Path]:
    var = summary[name]
    x, tick_labels = _axis_values(summary, parameter)
    groups: dict[str, list[int]] = {}
    for point in range(summary.sizes["point"]):
        key = ", ".join(f"{o}={summary[o].values[point]}" for o in others)
        groups.setdefault(key, []).append(point)
    cells = _cells(var)
    fig, axes = _figure(len(cells))
    for ax, (title, selection) in zip(axes, cells):
        cell = var.sel(selection)
        for key, points in groups.items():
            order = sorted(points, key=lambda p: x[p])
            mean = cell.sel(statistic="mean").values[order]
            low = mean - cell.sel(statistic="ci95_low").values[order]
            high = cell.sel(statistic="ci95_high").values[order] - mean
            ax.errorbar(x[order], mean, yerr=[low, high], marker="o", capsize=3, label=key or None)
        ax.set_xlabel(str(summary[parameter].attrs.get("path", parameter)))
        ax.set_ylabel(f"mean {_label(name)}, 95 % CI")
        ax.set_title(title)
        if tick_labels is not None:
            ax.set_xticks(range(len(tick_labels)), tick_labels)
        if len(groups) > 1 and len(groups) <= 8:
            ax.legend(fontsize=7)
    return _save(fig, out_dir / f"{name}_vs_{parameter}")


def write_summary_figures(results: xr.Dataset, summary: xr.Dataset, out_dir: str | Path,
                          metrics: list[str] | None = None) -> list[Path]:
    """Histograms of each metric (per point) and each metric against each swept parameter (PNG + PDF).

    ``metrics`` limits the figures to those metrics (default: all kept).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    parameters = [c for c in summary.coords if c not in ("point", "point_label", "has_wind", "agent", "fault",
                                                         "statistic") and summary[c].dims == ("point",)]
    varying = [p for p in parameters if len(set(map(str, summary[p].values))) > 1]  # fixed overrides left out
    written = []
    for name in metrics or metric_names(results):
        if not np.any(np.isfinite(results[name].values)):
            continue
        written += _histograms(results, name, out_dir)
        for parameter in varying:
            others = [p for p in varying if p != parameter]
            written += _versus(summary, name, parameter, others, out_dir)
    return written


# the paper's numbers ------------------------------------------------------
def _spread(summary: xr.Dataset, name: str, point: int, digits: int = 3, **cell) -> str:
    values = summary[name].isel(point=point).sel(cell)
    s = {stat: float(values.sel(statistic=stat)) for stat in STATISTICS}
    if not s["n"]:
        return "n/a"
    g = f".{digits}g"
    return (f"{s['mean']:{g}} ± {s['std']:{g}} (95 % CI of the mean [{s['ci95_low']:{g}}, {s['ci95_high']:{g}}]; "
            f"5-95 % [{s['q05']:{g}}, {s['q95']:{g}}]; n = {int(s['n'])})")


def _paper_points(summary: xr.Dataset) -> tuple[int, int]:
    wind = summary["has_wind"].values.astype(bool)
    if wind.sum() != 1 or (~wind).sum() != 1:
        raise ScenarioError(f"paper_campaign_rows needs exactly one sweep point with wind and one without; "
                            f"the campaign has {int(wind.sum())} with and {int((~wind).sum())} without")
    return int(np.flatnonzero(~wind)[0]), int(np.flatnonzero(wind)[0])


def paper_campaign_rows(summary: xr.Dataset, agent: str = "F1", fault: str = "f1") -> list[ComparisonRow]:
    """Rows for comparison.md: the paper's numbers against our mean, spread and CI over seeds.

    ``summary`` comes from a campaign with one point without wind and one with
    (``campaigns/paper_wind_seeds.toml``). Quantities: the F1 "maximum average
    fault estimation error" (paper: 0.26 % / 0.51 %, Fig. 16) and the
    disturbance amplitude ratio with / without wind (paper: up to 60.99, Fig. 13).
    """
    for name in ("relative_mean_error_pct", "relative_mean_abs_error_pct", *RATIO_VARIABLES.values()):
        if name not in summary:
            raise ScenarioError(f"the campaign summary lacks metric {name}; keep it in [metrics]")
    if agent not in summary["agent"].values.tolist():
        raise ScenarioError(f"agent {agent!r} not kept by the campaign; kept: {summary['agent'].values.tolist()}")
    still, windy = _paper_points(summary)
    cell = {"agent": agent, "fault": fault}
    n_runs = int(summary["runs_ok"].values[windy])
    rows = []
    for label, point, paper in (("no wind", still, "0.26 %"), ("with wind", windy, "0.51 %")):
        rows.append(ComparisonRow(
            f"{agent} maximum average fault estimation error, {label} (Fig. 16), over seeds", paper,
            f"{_spread(summary, 'relative_mean_error_pct', point, **cell)} % (signed mean); "
            f"{_spread(summary, 'relative_mean_abs_error_pct', point, **cell)} % (mean |e_f|)",
            "per run: 100 |mean(f - f_hat)| / max|f| and 100 mean|f - f_hat| / max|f| over t >= onset + 5 s; "
            "then mean ± standard deviation over runs, t-interval of the mean, 5 and 95 % quantiles",
            "the paper reports one simulation; our spread shows how much one draw can differ"))
    ratio = "; ".join(f"{key.replace('_', ' ')}: {_spread(summary, variable, windy)}"
                      for key, variable in RATIO_VARIABLES.items())
    rows.append(ComparisonRow(
        "Disturbance amplitude ratio, with / without wind (Fig. 13), over seeds", "up to 60.99", ratio,
        "per run: wingwatch.metrics.disturbance_ratio of the run's d against the same run's d with the wind "
        "switched off (same damage draws); then statistics over runs",
        f"{n_runs} runs; the pointwise ratio depends on the 5 % floor, see the single-run row"))
    return rows


def render_summary_table(summary: xr.Dataset, digits: int = 4) -> list[list[str]]:
    """Rows of strings (point, agent, fault, metric, n, mean, std, q05, q50, q95, CI) for printing."""
    out = []
    for row in summary_rows(summary):
        g = f".{digits}g"
        out.append([row["point_label"], row["agent"], row["fault"], row["metric"], f"{int(row['n'])}",
                    f"{row['mean']:{g}}", f"{row['std']:{g}}", f"{row['q05']:{g}}", f"{row['q50']:{g}}",
                    f"{row['q95']:{g}}", f"[{row['ci95_low']:{g}}, {row['ci95_high']:{g}}]"])
    return out
