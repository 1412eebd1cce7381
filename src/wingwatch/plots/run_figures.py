"""The figures of a simulation run, and of the paper's two cases: which are drawn, under which file names (with
the numbers of the paper's figures) and titles; :func:`write_run_figures` and :func:`write_paper_figures` draw
them, as ``wingwatch run`` does.

Apart from the figures themselves and from the writing of jobs (:mod:`wingwatch.plots.jobs`): this module only
lists the jobs of a run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from wingwatch.plots.data import MAX_AGENT_PANELS, RunSelection, TimeWindow, time_values
from wingwatch.plots.estimation_figures import (WIND_CASES, plot_control_inputs, plot_disturbance_comparison,
                                                plot_fault_error_comparison, plot_faults, plot_states, state_title)
from wingwatch.plots.files import FigureFiles
from wingwatch.plots.health_figures import plot_detection_statistic, plot_health_overview, plot_health_timeline
from wingwatch.plots.jobs import FigureJob, write_figures
from wingwatch.plots.readback import paper_states

__all__ = ["STATE_FIGURE_NUMBER", "ZOOM_MARGINS", "write_run_figures", "run_figure_jobs", "onset_window",
           "write_paper_figures", "paper_figure_jobs"]


#: Paper figure numbers of the state figures (Figs. 9-12).
STATE_FIGURE_NUMBER = {"X": 9, "Y": 10, "omega": 11, "psi": 12}


def _channel_names(ds: xr.Dataset, dim: str) -> list[tuple[str | None, str]]:
    """(channel argument, file-name suffix) per channel: no suffix when there is only one."""
    labels = [str(v) for v in ds[dim].values] if dim in ds.coords else []
    return [(None, "")] if len(labels) <= 1 else [(label, f"_{label}") for label in labels]


def write_run_figures(ds: xr.Dataset, out_dir: str | Path, stem: str = "", *, wind: bool | None = None,
                      run: RunSelection = 0, window: TimeWindow | None = None, workers: int = 1) -> FigureFiles:
    """Write every per-run figure (paper Figs. 9-12, 14 or 15, 17 or 18; health figures) as PNG and PDF.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of one run, or a batch (see ``run``).
    out_dir : str or Path
        Directory, created if needed.
    stem : str
        Appended to every file name: ``stem="_wind"`` gives ``fig09_states_X_wind.png``.
    wind : bool, optional
        Whether the run has wind, which picks the paper numbers 15/18 (wind)
        or 14/17 (no wind); default: whether ``ds`` has ``wind_speed``.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    workers : int
        Processes drawing the figures (:func:`write_figures`).

    Returns
    -------
    FigureFiles
        The files written, PNG and PDF for each figure, and the names of
        those not written, as they draw no data (:attr:`FigureFiles.skipped`).
    """
    return write_figures(run_figure_jobs(ds, "run", out_dir, stem, wind=wind, run=run, window=window), {"run": ds},
                         workers)


def run_figure_jobs(ds: xr.Dataset, key: str, out_dir: str | Path, stem: str = "", *, wind: bool | None = None,
                    run: RunSelection = 0, window: TimeWindow | None = None, zoom: bool = False) -> list[FigureJob]:
    """The jobs of :func:`write_run_figures` for ``ds``, which :func:`write_figures` will find under ``key``.

    Every title names the case ("without wind" or "with wind"). With a
    health monitor's ``health`` variable, the health timeline and the
    detection statistic (:func:`plot_detection_statistic`) are added; with
    ``zoom``, a companion of each fault figure over :func:`onset_window`,
    named with ``_zoom`` before the stem (``fig14_faults_zoom_no_wind``).
    """
    out_dir = Path(out_dir)
    wind = "wind_speed" in ds.data_vars if wind is None else bool(wind)
    case = "with wind" if wind else "without wind"
    window_and_run = {"run": run, "window": window}
    jobs = []
    paper = paper_states(ds)
    for state in map(str, ds["state"].values):
        number = STATE_FIGURE_NUMBER.get(state) if paper else None
        prefix = f"fig{number:02d}" if number else "fig"
        jobs.append(FigureJob(plot_states, (key,), out_dir, f"{prefix}_states_{state}{stem}",
                              {"state": state, "title": f"{state_title(state, paper)} {case}", **window_and_run}))
    zoomed = onset_window(ds) if zoom else None
    for channel, suffix in _channel_names(ds, "fault"):
        name = f"fig{15 if wind else 14}_faults{suffix}"
        options = {"title": f"Faults and their estimates {case}", "channel": channel, **window_and_run}
        jobs.append(FigureJob(plot_faults, (key,), out_dir, f"{name}{stem}", options))
        if zoomed is not None:
            jobs.append(FigureJob(plot_faults, (key,), out_dir, f"{name}_zoom{stem}", {
                **options, "title": f"Faults and their estimates {case}, around the onsets", "window": zoomed}))
    for channel, suffix in _channel_names(ds, "input"):
        jobs.append(FigureJob(plot_control_inputs, (key,), out_dir,
                              f"fig{18 if wind else 17}_control_inputs{suffix}{stem}",
                              {"title": f"Control inputs {case}", "channel": channel, **window_and_run}))
    if "health" in ds.data_vars:
        position = run if isinstance(run, (int, np.integer)) and not isinstance(run, bool) else 0  # "band": run 0
        jobs.append(FigureJob(plot_health_timeline, (key,), out_dir, f"health_timeline{stem}",
                              {"title": f"Health timeline {case}", "run": position, "window": window}))
        jobs.append(FigureJob(plot_detection_statistic, (key,), out_dir, f"detection_statistic{stem}",
                              {"title": f"Detection statistic and threshold {case}", "run": position,
                               "window": window}))
        if ds.sizes["agent"] > MAX_AGENT_PANELS:  # the others draw 12 of its UAVs: one figure of all of them
            jobs.append(FigureJob(plot_health_overview, (key,), out_dir, f"health_overview{stem}",
                                  {"title": f"Health of every UAV {case}", "run": position, "window": window}))
    return jobs


#: Seconds of a zoomed fault figure before the first fault onset and after the last.
ZOOM_MARGINS = (10.0, 40.0)


def onset_window(ds: xr.Dataset) -> TimeWindow | None:
    """The interval around the fault onsets drawn by the zoomed fault figures (s); None without an onset.

    From ZOOM_MARGINS before the first onset to after the last, within the
    records: (0, 60) for the paper's onsets at 10 and 20 s.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``fault_onset`` (s, inf for none) and the record times.

    Examples
    --------
    >>> ds = xr.Dataset({"fault_onset": ("agent", [20.0, 10.0, np.inf])}, coords={"time": np.arange(0.0, 400.0)})
    >>> onset_window(ds)
    (0.0, 60.0)
    """
    onsets = ds["fault_onset"].values if "fault_onset" in ds.variables else np.array([])
    onsets = onsets[np.isfinite(onsets)]
    if not onsets.size:
        return None
    t = time_values(ds)
    start, end = max(float(t[0]), float(onsets.min()) - ZOOM_MARGINS[0]), min(float(t[-1]),
                                                                               float(onsets.max()) + ZOOM_MARGINS[1])
    return (start, end) if np.count_nonzero((t >= start) & (t <= end)) >= 2 else None


def write_paper_figures(ds_without: xr.Dataset, ds_with: xr.Dataset, out_dir: str | Path, *,
                        agent: str = "F1", run: RunSelection = 0, window: TimeWindow | None = None,
                        workers: int = 1) -> FigureFiles:
    """Write the paper's Figs. 9-18 for a case without and a case with wind.

    The comparison figures are ``fig13_disturbance_comparison`` and
    ``fig16_fault_error_comparison``; the per-run figures of each case
    (:func:`write_run_figures`) get the suffix ``_no_wind`` or ``_wind``,
    and each fault figure a zoomed companion over :func:`onset_window`
    (``fig14_faults_zoom_no_wind``, ``fig15_faults_zoom_wind``).

    Parameters
    ----------
    ds_without, ds_with : xarray.Dataset
        Results without and with wind (same formation).
    out_dir : str or Path
        Directory, created if needed.
    agent : str
        UAV of the fault-error comparison (the paper shows follower 1).
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    workers : int
        Processes drawing the figures (:func:`write_figures`).

    Returns
    -------
    FigureFiles
        The files written, PNG and PDF for each figure, and the names of
        those not written, as they draw no data (:attr:`FigureFiles.skipped`).
    """
    return write_figures(paper_figure_jobs(ds_without, ds_with, out_dir, agent=agent, run=run, window=window),
                         {"without": ds_without, "with": ds_with}, workers)


def paper_figure_jobs(ds_without: xr.Dataset, ds_with: xr.Dataset, out_dir: str | Path, *, agent: str = "F1",
                      run: RunSelection = 0, window: TimeWindow | None = None) -> list[FigureJob]:
    """The jobs of :func:`write_paper_figures`; :func:`write_figures` finds the cases as "without" and "with"."""
    out_dir = Path(out_dir)
    window_and_run = {"run": run, "window": window}
    jobs = [FigureJob(plot_disturbance_comparison, ("without", "with"), out_dir,
                      f"fig13_disturbance_comparison{suffix}",
                      {"channel": channel, "labels": WIND_CASES, **window_and_run})
            for channel, suffix in _channel_names(ds_without, "disturbance")]
    jobs += [FigureJob(plot_fault_error_comparison, ("without", "with"), out_dir,
                       f"fig16_fault_error_comparison{suffix}",
                       {"agent": agent, "channel": channel, "labels": WIND_CASES, **window_and_run})
             for channel, suffix in _channel_names(ds_without, "fault")]
    for ds, key, stem, wind in ((ds_without, "without", "_no_wind", False), (ds_with, "with", "_wind", True)):
        jobs += run_figure_jobs(ds, key, out_dir, stem, wind=wind, run=run, window=window, zoom=True)
    return jobs
