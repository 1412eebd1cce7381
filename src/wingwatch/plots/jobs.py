"""Figure jobs: a figure to draw from named datasets and save under a name (:class:`FigureJob`), and
:func:`write_figures`, which draws and saves the jobs whose variables the datasets hold, here or in a pool of
spawned processes.

Apart from the choice of figures (:mod:`wingwatch.plots.run_figures`): the flight figures and the campaign summary
hand their own jobs to :func:`write_figures`. A job is pickled to the process that draws it, so its plotting
function is a module-level one.
"""

from __future__ import annotations

import multiprocessing
import signal
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import xarray as xr
from matplotlib.figure import Figure

from wingwatch.errors import WingwatchWarning, caller_stacklevel
from wingwatch.formatting import counted
from wingwatch.plots.appearance import SETTINGS_STACK, FigureSettings, current_settings
from wingwatch.plots.estimation_figures import (plot_control_inputs, plot_disturbance_comparison,
                                                plot_fault_error_comparison, plot_faults, plot_states)
from wingwatch.plots.files import FigureFiles, save_drawn
from wingwatch.plots.health_figures import plot_detection_statistic, plot_health_overview, plot_health_timeline

__all__ = ["FIGURES_PER_PROCESS", "POOL_STOP_SECONDS", "FIGURE_VARIABLES", "FigureJob", "drawable_jobs",
           "FiguresLeftOutWarning", "left_out_notes", "write_figures",
           "stop_pool"]


#: Fewest figures per drawing process of :func:`write_figures` (each costs about a second to start).
FIGURES_PER_PROCESS = 3

#: The variables each figure of :mod:`wingwatch.plots` draws, from each dataset it is given.
FIGURE_VARIABLES: dict[Callable[..., Figure], tuple[str, ...]] = {
    plot_states: ("x", "x_hat"),
    plot_faults: ("f", "f_hat"),
    plot_control_inputs: ("u",),
    plot_health_timeline: ("health",),
    plot_health_overview: ("health",),
    plot_detection_statistic: ("f_hat", "health"),
    plot_disturbance_comparison: ("d",),
    plot_fault_error_comparison: ("f", "f_hat"),
}


@dataclass(frozen=True)
class FigureJob:
    """One figure to draw and save: ``plot(*(datasets[key] for key in data), **options)`` as ``name``.

    ``plot`` is a module-level plotting function (so that a job can be sent
    to another process), ``data`` names the datasets it draws from (keys of
    the mapping given to :func:`write_figures`), ``directory`` and ``name``
    where :func:`~wingwatch.plots.save_figure` writes it; ``needs``, the variables it draws
    from each (:data:`FIGURE_VARIABLES` of its ``plot``, unless given).
    """

    plot: Callable[..., Figure]
    data: tuple[str, ...]
    directory: Path
    name: str
    options: Mapping = field(default_factory=dict)
    needs: tuple[str, ...] | None = None

    def missing(self, datasets: Mapping[str, xr.Dataset]) -> list[str]:
        """The variables this figure draws that its datasets (among ``datasets``) lack, each once."""
        needs = FIGURE_VARIABLES.get(self.plot, ()) if self.needs is None else self.needs
        lacking = [name for key in self.data for name in needs if name not in datasets[key].data_vars]
        return list(dict.fromkeys(lacking))


def drawable_jobs(jobs: Iterable[FigureJob], datasets: Mapping[str, xr.Dataset]
                  ) -> tuple[list[FigureJob], list[tuple[FigureJob, list[str]]]]:
    """The ``jobs`` whose variables ``datasets`` hold, and the others, each with the variables it lacks.

    For results recorded with fewer variables (``[simulation] record``,
    ``Simulation.run(variables=...)``): :func:`write_figures`, and so
    ``wingwatch run``, draws the figures it can and names the others
    (:func:`left_out_notes`).
    """
    drawable, left_out = [], []
    for job in jobs:
        lacking = job.missing(datasets)
        if lacking:
            left_out.append((job, lacking))
        else:
            drawable.append(job)
    return drawable, left_out


class FiguresLeftOutWarning(WingwatchWarning):
    """Figures a writer did not draw, as they draw variables the results lack (not recorded); it drew the others,
    and returns those left out as :attr:`FigureFiles.left_out`."""


def left_out_notes(left_out: Iterable[tuple[FigureJob, Sequence[str]]]) -> list[str]:
    """What :func:`drawable_jobs` left out, a note per figure: ``figure fig09_states_X: it draws x, x_hat``."""
    return [f"figure {job.name}: it draws {', '.join(lacking)}" for job, lacking in left_out]


def write_figures(jobs: Iterable[FigureJob], datasets: Mapping[str, xr.Dataset], workers: int = 1) -> FigureFiles:
    """Draw and save every job whose variables ``datasets`` hold (PNG and PDF), in ``workers`` processes; return
    the files in the jobs' order, as :attr:`FigureFiles.skipped` the names of the figures not written, as they
    draw no data (:func:`save_drawn`), and as :attr:`FigureFiles.left_out` those not drawn, as they draw
    variables the datasets lack (:func:`drawable_jobs`), of which a :class:`FiguresLeftOutWarning` tells.

    Drawing is most of the time of ``wingwatch run`` (matplotlib's layout,
    ticks and text, 1-5 s per figure: docs/figures.md), and figures are independent:
    with ``workers`` > 1 a pool of fresh (spawned) processes draws them, each
    receiving the datasets once, at most one process per
    ``FIGURES_PER_PROCESS`` figures (a process takes about a second to
    start). The files are the same either way. A script
    calling this with ``workers`` > 1 must guard its top level with
    ``if __name__ == "__main__":``, as for any spawned process. Where
    processes cannot be started, or one dies, the figures are drawn here
    instead (errors of the plotting itself are raised as they are).

    A dataset opened lazily from its file (:func:`wingwatch.results.open_results`)
    is sent as what to read, not as its values: each process then reads
    from the file what its figures draw (the UAVs shown, of the run drawn),
    and the results of a large formation are neither copied for the
    processes nor held by each. An in-memory dataset is sent whole, a copy
    in every process. The processes draw with the :func:`~wingwatch.plots.figure_settings` in force here.
    """
    jobs, left_out = drawable_jobs(jobs, datasets)
    if left_out:
        warnings.warn(f"{counted(len(left_out), 'figure')} not drawn, as the results lack variables they draw "
                      f"(not recorded: Simulation.run(variables=...), [simulation] record): "
                      f"{'; '.join(left_out_notes(left_out))}", FiguresLeftOutWarning,
                      stacklevel=caller_stacklevel())
    files = _draw_in_pool(jobs, datasets, min(workers, len(jobs) // FIGURES_PER_PROCESS))
    if files is None:
        files = [_draw_job(job, datasets) for job in jobs]
    written = FigureFiles()
    for job, paths in zip(jobs, files):
        written.add(job.name, paths)
    written.left_out = {job.name: lacking for job, lacking in left_out}
    return written


def _draw_in_pool(jobs: list[FigureJob], datasets: Mapping[str, xr.Dataset], processes: int) -> list | None:
    """Each job's files, drawn by a pool of ``processes`` spawned processes; None for fewer than two processes,
    or where they cannot be started or one dies."""
    if processes < 2:
        return None
    try:
        with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_receive_datasets, initargs=(dict(datasets), current_settings())) as pool:
            try:
                return list(pool.map(_draw_received, jobs))
            except KeyboardInterrupt:
                stop_pool(pool)
                raise
    except (BrokenProcessPool, OSError):
        return None


#: Seconds a figure process is given to end once told to (SIGTERM) before it is killed.
POOL_STOP_SECONDS = 2.0


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the figures ``pool`` has not begun and end its processes now, for a Ctrl-C while they draw.

    Leaving the block of the pool would wait for every figure, and a process
    idle on its queue is joined at Python's exit for good: the command
    printed ``interrupted`` and never ended. The file a process was saving
    is left under its temporary name (:func:`~wingwatch.results.partial_file`), never its own.
    The pool's managing thread is waited for too: at Python's exit, waking
    it while it closed its pipe printed a traceback (``OSError: [Errno 9]
    Bad file descriptor``, Python 3.11).
    """
    # the executor has no public handle on its processes, nor on its thread
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(POOL_STOP_SECONDS)
        if process.is_alive():
            process.kill()
            process.join()
    if manager is not None:
        manager.join(POOL_STOP_SECONDS)


def _draw_job(job: FigureJob, datasets: Mapping[str, xr.Dataset]) -> list[Path]:
    """Draw one job and save it (:func:`save_drawn`): its files, none for a figure that draws no data."""
    return save_drawn(job.plot(*(datasets[key] for key in job.data), **job.options), job.directory, job.name)


_RECEIVED: dict[str, xr.Dataset] = {}


def _receive_datasets(datasets: dict[str, xr.Dataset], settings: FigureSettings) -> None:
    """Pool initializer: keep the datasets every job of this process draws from, and draw with the caller's
    figure ``settings`` (:func:`~wingwatch.plots.figure_settings`).

    A Ctrl-C is ignored here: the command's process, which a terminal
    interrupts too, ends the pool (:func:`stop_pool`); a figure process
    interrupted besides it printed its traceback, and the pool's closing one.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _RECEIVED.update(datasets)
    SETTINGS_STACK.append(settings)


def _draw_received(job: FigureJob) -> list[Path]:
    return _draw_job(job, _RECEIVED)
