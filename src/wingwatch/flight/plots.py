"""Figures and animation of a formation flight, from the results Dataset.

The functions read the flight variables (``pos_x``, ``pos_y``, ``heading``,
``slot_error_x``, ``slot_error_y``, time x agent), the control input
(``u_cmd`` or ``u``, time x agent x input) and, when present, ``fault_onset``
(agent, s, inf for none). Agent names come from the ``agent`` coordinate
(L, F1, ... in the paper's notation). A batch Dataset (with ``run``) is
plotted for one run. Matplotlib is used through its object API (no pyplot
state), so the functions are safe in worker processes.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from wingwatch.errors import ScenarioError
from wingwatch.plots import FigureJob, write_figures

__all__ = ["plot_trajectories", "plot_slot_errors", "plot_control_inputs", "write_flight_figures",
           "flight_figure_jobs", "animate"]

FAULT_COLOR = "tab:red"


def _one_run(ds: xr.Dataset, run: int) -> xr.Dataset:
    for name in ("pos_x", "pos_y", "slot_error_x", "slot_error_y"):
        if name not in ds:
            raise ScenarioError(f"the results have no flight variable {name!r}; was the [flight] layer enabled?")
    if "run" in ds.dims:
        if not 0 <= run < ds.sizes["run"]:
            raise ScenarioError(f"run {run} is not in the results (0..{ds.sizes['run'] - 1})")
        ds = ds.isel(run=run)
    return ds


def _names(ds: xr.Dataset) -> list[str]:
    return [str(name) for name in ds["agent"].values]


def _onsets(ds: xr.Dataset) -> np.ndarray:
    if "fault_onset" in ds:
        return np.asarray(ds["fault_onset"].values, dtype=float).reshape(-1)
    return np.full(ds.sizes["agent"], np.inf)


def _shown(ds: xr.Dataset, max_agents: int) -> list[int]:
    """Agents drawn in line plots: all up to ``max_agents``, else the first ones plus every faulty one."""
    n = ds.sizes["agent"]
    if n <= max_agents:
        return list(range(n))
    faulty = [int(k) for k in np.flatnonzero(np.isfinite(_onsets(ds)))]
    return sorted(set(range(max_agents)) | set(faulty[:max_agents]))


def _label(name: str, onset: float) -> str:
    return f"{name} (fault at {onset:g} s)" if np.isfinite(onset) else name


def _new_figure(width: float = 6.4, height: float = 4.2, layout: str | None = "constrained") -> Figure:
    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def plot_trajectories(ds: xr.Dataset, run: int = 0, max_agents: int = 12, snapshots: int = 4) -> Figure:
    """Ground tracks of every UAV with formation snapshots; faulty UAVs marked at their onset."""
    ds = _one_run(ds, run)
    x, y = ds["pos_x"].transpose("time", "agent").values, ds["pos_y"].transpose("time", "agent").values
    times, names, onsets = ds["time"].values, _names(ds), _onsets(ds)
    fig = _new_figure(6.4, 5.0)
    ax = fig.add_subplot()
    n = len(names)
    for k in np.linspace(0, times.size - 1, snapshots).astype(int):
        ax.plot(x[k], y[k], ".", color="0.6", ms=3, zorder=1)
        ax.annotate(f"{times[k]:g} s", (x[k, 0], y[k, 0]), textcoords="offset points", xytext=(4, 4),
                    fontsize=7, color="0.4")
    if n > max_agents:
        ax.plot(x[-1], y[-1], ".", color="tab:blue", ms=2, label=f"all {n} UAVs at {times[-1]:g} s")
    for j in _shown(ds, max_agents):
        line, = ax.plot(x[:, j], y[:, j], lw=1.8 if j == 0 else 1.0, label=_label(names[j], onsets[j]))
        ax.plot(x[0, j], y[0, j], "o", color=line.get_color(), ms=4)
        if np.isfinite(onsets[j]) and onsets[j] <= times[-1]:
            k = int(np.searchsorted(times, onsets[j]))
            ax.plot(x[k, j], y[k, j], "X", color=FAULT_COLOR, ms=9, mec="k", mew=0.5, zorder=5)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Ground tracks (o: start, X: fault onset, grey: formation snapshots)", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return fig


def plot_slot_errors(ds: xr.Dataset, run: int = 0, max_agents: int = 12, tolerance: float | None = None) -> Figure:
    """Slot error |e_F| (m) of every UAV against time, linear and logarithmic."""
    ds = _one_run(ds, run)
    error = np.hypot(ds["slot_error_x"].transpose("time", "agent").values,
                     ds["slot_error_y"].transpose("time", "agent").values)
    times, names, onsets = ds["time"].values, _names(ds), _onsets(ds)
    fig = _new_figure(6.4, 5.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for j in _shown(ds, max_agents):
        style = "--" if j == 0 else "-"
        label = _label(names[j], onsets[j]) + (" (path error)" if j == 0 else "")
        top.plot(times, error[:, j], style, lw=1.0, label=label)
        bottom.semilogy(times, np.maximum(error[:, j], 1e-4), style, lw=1.0)
    for ax in (top, bottom):
        if tolerance is not None:
            ax.axhline(tolerance, color="k", lw=0.7, ls=":")
        for onset in onsets[np.isfinite(onsets)]:
            ax.axvline(onset, color=FAULT_COLOR, lw=0.7, ls=":")
        ax.grid(alpha=0.3)
    top.set_ylabel("slot error |e_F| (m)")
    bottom.set_ylabel("|e_F| (m), log scale")
    bottom.set_xlabel("time (s)")
    top.legend(fontsize=7, ncol=2)
    return fig


def plot_control_inputs(ds: xr.Dataset, run: int = 0, max_agents: int = 12) -> Figure:
    """PNG lateral-acceleration command u (m/s^2) of every UAV against time (cf. paper Figs. 17-18)."""
    ds = _one_run(ds, run)
    name = "u_cmd" if "u_cmd" in ds else "u"
    if name not in ds:
        raise ScenarioError("the results have no control input (u_cmd or u)")
    u = ds[name]
    u = (u.isel(input=0) if "input" in u.dims else u).transpose("time", "agent").values
    times, names, onsets = ds["time"].values, _names(ds), _onsets(ds)
    fig = _new_figure()
    ax = fig.add_subplot()
    for j in _shown(ds, max_agents):
        ax.plot(times, u[:, j], lw=0.8, label=_label(names[j], onsets[j]))
    for onset in onsets[np.isfinite(onsets)]:
        ax.axvline(onset, color=FAULT_COLOR, lw=0.7, ls=":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("control input u (m/s$^2$)")
    ax.set_title("PNG lateral-acceleration command" if name == "u_cmd" else "applied control input", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return fig


def write_flight_figures(dataset: xr.Dataset, out_dir: str | Path, run: int = 0, workers: int = 1) -> list[Path]:
    """Write the trajectory, slot-error and control-input figures as PNG and PDF, in ``workers`` processes."""
    return write_figures(flight_figure_jobs("flight", out_dir, run), {"flight": dataset}, workers)


def flight_figure_jobs(key: str, out_dir: str | Path, run: int = 0) -> list[FigureJob]:
    """The jobs of :func:`write_flight_figures`, drawing the dataset found under ``key``."""
    return [FigureJob(make, (key,), Path(out_dir), stem, {"run": run})
            for stem, make in (("flight_trajectories", plot_trajectories), ("flight_slot_errors", plot_slot_errors),
                               ("flight_control_inputs", plot_control_inputs))]


def animate(dataset: xr.Dataset, out_path: str | Path, run: int = 0, fps: int = 15, max_frames: int = 200,
            trail: float = 20.0) -> Path:
    """Animate the formation to a GIF (Pillow) or MP4 (ffmpeg); faulty UAVs turn red at their onset.

    Parameters
    ----------
    dataset : xarray.Dataset
        Results with the flight variables.
    out_path : path
        Ending in ``.gif`` or ``.mp4`` (the latter needs ffmpeg on PATH).
    run : int
        Run of a batch to show.
    fps, max_frames : int
        Frame rate and the largest number of frames (samples are skipped evenly).
    trail : float
        Length of the track drawn behind each UAV, s.
    """
    out = Path(out_path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ScenarioError(f"animation file must end in .gif or .mp4, got {out.name!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ScenarioError("writing .mp4 needs ffmpeg on PATH, which was not found; write a .gif instead")
    if fps < 1 or max_frames < 2 or not 0 <= trail < math.inf:  # (nan fails the comparison)
        raise ScenarioError(f"need fps >= 1, max_frames >= 2 and a finite trail >= 0 s, got fps {fps}, "
                            f"max_frames {max_frames}, trail {trail}")
    ds = _one_run(dataset, run)
    x, y = ds["pos_x"].transpose("time", "agent").values, ds["pos_y"].transpose("time", "agent").values
    heading = ds["heading"].transpose("time", "agent").values if "heading" in ds else None
    times, names, onsets = ds["time"].values, _names(ds), _onsets(ds)
    frames = np.unique(np.linspace(0, times.size - 1, min(max_frames, times.size)).astype(int))
    n_trail = max(1, int(round(trail / max(times[1] - times[0], 1e-12)))) if times.size > 1 else 1
    fig = _new_figure(6.0, 5.0, layout=None)  # a fixed layout: re-solving it per frame is slow
    ax = fig.add_axes((0.13, 0.1, 0.82, 0.82))
    pad = 0.05 * max(np.ptp(x), np.ptp(y), 1.0)
    ax.set_xlim(x.min() - pad, x.max() + pad)
    ax.set_ylim(y.min() - pad, y.max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(alpha=0.3)
    labelled = len(names) <= 12
    trails = [ax.plot([], [], lw=0.8, color="0.5")[0] for _ in names] if labelled else []
    dots = ax.scatter(x[0], y[0], s=30 if labelled else 4, c=["tab:blue"] * len(names), zorder=3)
    quiver = ax.quiver(x[0], y[0], np.cos(heading[0]), np.sin(heading[0]), angles="xy", scale=25,
                       width=0.004, color="k") if heading is not None and labelled else None
    texts = [ax.text(x[0, j], y[0, j], f" {name}", fontsize=7) for j, name in enumerate(names)] if labelled else []
    clock = ax.set_title("")

    def draw(k: int):
        colors = np.where((onsets <= times[k]), FAULT_COLOR, "tab:blue")
        colors[0] = "k" if onsets[0] > times[k] else FAULT_COLOR
        dots.set_offsets(np.column_stack([x[k], y[k]]))
        dots.set_color(colors)
        start = max(0, k - n_trail)
        for j, line in enumerate(trails):
            line.set_data(x[start:k + 1, j], y[start:k + 1, j])
        for j, text in enumerate(texts):
            text.set_position((x[k, j], y[k, j]))
            text.set_color(colors[j])
        if quiver is not None:
            quiver.set_offsets(np.column_stack([x[k], y[k]]))
            quiver.set_UVC(np.cos(heading[k]), np.sin(heading[k]))
        faulty = [names[j] for j in np.flatnonzero(onsets <= times[k])]
        clock.set_text(f"t = {times[k]:.1f} s" + (f"   faulty (red): {', '.join(faulty[:6])}" if faulty else ""))
        return [dots, clock, *trails, *texts]

    animation = FuncAnimation(fig, draw, frames=frames, blit=False)
    writer = PillowWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps)
    out.parent.mkdir(parents=True, exist_ok=True)
    animation.save(out, writer=writer, dpi=90)
    return out
