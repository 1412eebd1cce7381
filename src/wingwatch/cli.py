"""The ``wingwatch`` command line: parse, call the library, print.

Commands: ``run`` (a scenario file, or ``paper`` for the paper's two cases
with a comparison report), ``check`` (validate a scenario without running
it), ``list`` (the built-in scenarios and campaigns), and the commands
registered by the design, flight and campaign modules.
Errors in the input are printed as one readable message and exit code 2;
warnings as a line each. Messages and echoed input are printed as they are,
never read as rich markup (``[flight]`` is text, not a style).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import sys
import warnings
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, NoReturn, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table
from typer.core import TyperGroup, TyperOption

from wingwatch.errors import (BatchCouplingError, InputFileMissingError, RecordMemoryError, ResultsWriteError,
                              ScenarioError, SimulationError, SimulationInterrupted, WingwatchError, failure_reason,
                              seconds)
from wingwatch.cli_figures import (FIGURE_RECORD, DpiOption, FigureSizeOption, TitlesOption, drawn_files,
                                   earlier_figures, figure_options, write_recorded)
from wingwatch.formatting import and_listed, listed
from wingwatch.interrupts import NOT_STARTED, held_interrupt
from wingwatch.memory import available_memory, check_memory, leader_only_text, memory_limit
from wingwatch.tomlfiles import naming_file


#: click's UsageError, of the click that typer uses (from typer 0.29 a copy of its own, typer._click).
_USAGE_ERROR = next(kind for kind in typer.BadParameter.__mro__ if kind.__name__ == "UsageError")


@contextmanager
def _usage_errors():
    """Print a usage error of click's own parsing (an unknown option, a value out of its range) as the one
    ``error:`` line of every wingwatch error, with the command's ``--help`` to see, and exit with code 2.

    typer printed a Usage line, a "Try ... --help" line and a boxed panel.
    A command given no arguments still prints its help (click's
    NoArgsIsHelpError). A Ctrl-C that reaches here came before the command
    began (every command says what it kept from its first line on: its
    :func:`_user_errors`), while typer still read the arguments (importing
    pydantic for them, a second or more on a busy machine): typer ended
    with code 130 without a word.
    """
    try:
        yield
    except KeyboardInterrupt:
        _exit_interrupted(NOT_STARTED)
    except _USAGE_ERROR as exc:  # BadParameter (--dpi 5) is one
        if type(exc).__name__ == "NoArgsIsHelpError":  # as typer tells it (it is not public)
            raise
        hint = f"; see '{exc.ctx.command_path} --help'" if exc.ctx is not None else ""
        _print_error(f"{exc.format_message().rstrip('.')}{hint}")
        raise typer.Exit(code=2) from None


class _CommandLine(TyperGroup):
    """The ``wingwatch`` group, whose parsing (and that of its commands and groups, which it invokes) reports
    usage errors as :func:`_usage_errors` says."""

    def make_context(self, info_name, args, parent=None, **extra):
        with _usage_errors():
            return super().make_context(info_name, args, parent, **extra)

    def invoke(self, ctx):
        with _usage_errors():
            return super().invoke(ctx)


def _flag_type(option: TyperOption, ctx: typer.Context) -> str | None:
    """No type for a flag in the help (``--help``, ``--quiet``), which takes no value; that of typer for others.

    typer showed ``<bool>`` beside every flag (``wingwatch --help``: ``--help <bool>``), as if it took a value.
    """
    return None if option.is_flag else _typer_option_type(option, ctx)


_typer_option_type = getattr(TyperOption, "display_type_rich", None)  # typer before 0.29 shows no types
if _typer_option_type is not None:
    TyperOption.display_type_rich = _flag_type

app = typer.Typer(add_completion=False, no_args_is_help=True, cls=_CommandLine,
                  help="Fault estimation and health monitoring for leader-follower UAV formations.")


class ReportConsole(Console):
    """A console for stdout that falls silent when its reader closes the pipe (``wingwatch ... | head``).

    rich's default answer to a broken pipe is ``SystemExit(1)`` from inside
    the print, which skips the rest of the command: ``design --json`` then
    wrote no file. A reader that has seen enough is no error, so the
    command finishes its work, writes its files and exits as it would have;
    what it still prints goes to the null device (so does Python's final
    flush of stdout, which would otherwise fail too).
    """

    def on_broken_pipe(self) -> None:
        """Print nothing more, and point stdout at the null device."""
        self.quiet = True
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


#: Messages (progress, warnings, errors, what was written) go to stderr, and reports (check's findings) to
#: stdout, so that ``wingwatch check FILE > report.txt`` keeps the report.
console = Console(stderr=True, soft_wrap=True)
report = ReportConsole(soft_wrap=True)


#: Seconds after a fault's onset left out of the fault-estimation metrics (their transient).
SETTLE = 5.0


def _warn(message) -> None:
    """Print ``message`` as a warning line, as it is."""
    console.print(f"[yellow]warning:[/] {escape(str(message))}", highlight=False)


def _exit_interrupted(said: str = "") -> NoReturn:
    """End a command that a Ctrl-C stopped: ``interrupted`` and ``said`` (what it kept and where), exit code 130."""
    console.print(f"[yellow]interrupted[/]{escape(said)}", highlight=False)
    raise typer.Exit(code=130) from None


def _print_error(reason: str) -> None:
    """Print ``reason`` as the ``error:`` line of a command that fails, as it is."""
    console.print(f"[bold red]error:[/] {escape(reason)}", highlight=False)


@contextmanager
def _user_errors(kept: str = ""):
    """Turn wingwatch errors into a one-line message and exit code 2, and warnings into a line each; a Ctrl-C that
    no step of the command reports itself into the line ``interrupted`` followed by ``kept`` (what was kept and
    where, e.g. `` while reading X: nothing was written to OUT``), exit code 130.

    An OSError (an output that cannot be written, a full disk) is such an
    error too: its message names the file and the reason. A warning is
    printed once per command, however often the command builds what
    raises it (``run paper`` builds each case's scenario several times).
    Yields that display, ``show_once(message, note="")``, for warnings that
    come from elsewhere (a campaign's workers): a message already shown is
    not shown again, a new one with ``note`` in parentheses after it; nor
    is a campaign's warning naming its sweep point whose message was shown
    without the point (``run paper`` builds its cases, then their campaign).
    """
    shown: set[str] = set()

    def show_once(message, *_, note: str = ""):
        text = str(message)
        point = re.match(r"sweep point [^:]+: ", text)  # run paper's seed campaign repeats its cases' advice
        if text not in shown and (point is None or text[point.end():] not in shown):
            shown.add(text)
            _warn(f"{message} ({note})" if note else message)

    with warnings.catch_warnings():
        warnings.showwarning = show_once
        try:
            yield show_once
        except (WingwatchError, OSError) as exc:
            _print_error(failure_reason(exc) if isinstance(exc, OSError) else str(exc))
            raise typer.Exit(code=2) from None
        except KeyboardInterrupt:  # where no step says what it kept (a run, a campaign say so themselves)
            _exit_interrupted(kept)


def command_line(ctx: typer.Context) -> str:
    """The command being run, as a shell line: ``wingwatch``, its (sub)commands, and the arguments and options
    given, those left at their defaults not: the ``history`` of the files it writes
    (:func:`wingwatch.provenance.file_attrs`).

    ``wingwatch run scenarios/x.toml --seed 7`` however it was started
    (``python -m wingwatch``, the installed script); options by their first
    name, quoted for the shell where need be.
    """
    words = []
    for param in ctx.command.params:
        if ctx.get_parameter_source(param.name).name not in ("COMMANDLINE", "ENVIRONMENT"):
            continue
        value = ctx.params[param.name]
        if param.param_type_name == "argument":
            words.append(str(value))
        elif getattr(param, "is_flag", False):
            words += (param.opts if value else param.secondary_opts)[:1]
        else:
            words += [param.opts[0], str(value)]
    while ctx.parent is not None:  # the root's name is the program's as started (python -m wingwatch)
        words.insert(0, ctx.info_name)
        ctx = ctx.parent
    return shlex.join(["wingwatch", *words])


def _print_batch_warnings(report, show_once: Callable[..., None]) -> None:
    """Each distinct warning of a campaign's batches (``report``: a CampaignReport) once, with how often.

    Called after the progress bar. Those already shown in this process (the
    sweep points' checks raise the warnings of building their simulations,
    as every batch of the point does) are not shown again.
    """
    batches = report.batches + report.earlier_batches
    for raised in report.warnings:
        times = "" if raised.count == raised.batches else f" {raised.count} times"
        show_once(raised.message, note=f"raised{times} in {raised.batches} of {batches} batches")


def _check_writable(path: Path) -> Path:
    """``path``, refused with an error naming why when no file can be written there; nothing is left behind.

    Called before the work whose output goes to ``path``, so that a
    mistyped path costs no run. Permissions do not tell it all (root may
    write anywhere, but not in /proc; a read-only file system): the folder
    ``path`` needs first is made and removed, or, when it exists, a file
    written in it and removed (:func:`_try_writing_in`).
    """
    if path.is_dir():
        raise WingwatchError(f"cannot write {path}: it is a directory")
    folder = next(parent for parent in path.parents if parent.exists())
    if not folder.is_dir():
        raise WingwatchError(f"cannot write {path}: {folder} is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise WingwatchError(f"cannot write {path}: no permission to write in {folder}")
    try:
        _try_writing_in(folder, path)
    except OSError as exc:
        raise WingwatchError(f"cannot write {path}: {folder} takes no new file or folder "
                             f"({exc.strerror or failure_reason(exc)})") from None
    return path


def _try_writing_in(folder: Path, path: Path) -> None:
    """Make and remove the first folder of ``path`` missing under ``folder`` (which exists), or, where none is
    missing, write and remove a file in ``folder``; the OSError of the system when it refuses."""
    import tempfile

    missing = [parent for parent in path.parents if not parent.exists()]
    if missing:
        missing[-1].mkdir()
        missing[-1].rmdir()
        return
    with tempfile.NamedTemporaryFile(dir=folder, prefix=".wingwatch-probe-"):
        pass


@contextmanager
def _progress_display(quiet: bool, *columns, description: str = ""):
    """A rich progress display of one task with ``columns``; yields ``update(completed, total, **fields)``.

    None when ``quiet``. The display starts at the first update, not before:
    its refresh thread would keep a campaign's cluster from forking its
    workers (:mod:`wingwatch.campaign.cluster`).
    """
    if quiet:
        yield None
        return
    bar = Progress(*columns, console=console)
    task = None

    def update(completed: float, total: float, **fields) -> None:
        nonlocal task
        if task is None:
            bar.start()
            task = bar.add_task(escape(description), total=total, completed=completed, **fields)
        bar.update(task, total=total, completed=completed, **fields)

    try:
        yield update
    finally:
        bar.stop()


@contextmanager
def _status(message: str, quiet: bool):
    """A spinner with ``message`` while a step without a progress bar runs (building a large formation's
    scenario, writing its results: a minute each at 10,000 UAVs); nothing when ``quiet``."""
    if quiet:
        yield
        return
    with console.status(escape(message)):
        yield


@contextmanager
def _progress(label: str, quiet: bool):
    """A progress bar over simulated time; yields a callback taking the done fraction (None if quiet)."""
    with _progress_display(quiet, TextColumn("[bold]{task.description}"), BarColumn(),
                           TextColumn("{task.percentage:>5.1f} %"), TimeElapsedColumn(), TimeRemainingColumn(),
                           description=label) as update:
        yield None if update is None else (lambda fraction: update(fraction, 1.0))


def _write_partial(partial, out_dir: Path, quiet: bool, history: str) -> str:
    """Write a run's partial results (:class:`~wingwatch.simulate.PartialResults`) to OUT/results_partial.nc, made
    by the command ``history``.

    Returns the sentence that says where they are, for the message of the
    interruption or of the error. A name apart from results.nc, so that no
    tool takes them for a finished run's, nor do they replace one.
    """
    from wingwatch.provenance import file_attrs
    from wingwatch.results import write_results

    path = out_dir / "results_partial.nc"
    with _status(f"writing what was simulated to {path}", quiet):
        write_results(partial.dataset().assign_attrs(file_attrs(history)), path)
    return (f"what was simulated before t = {seconds(partial.until)} is in {path} (attribute simulated_until; "
            "no metrics or figures)")


#: The files ``wingwatch run`` writes in OUT: removed when a run starts there (:func:`_remove_earlier_outputs`).
RUN_OUTPUTS = ("results.nc", "results_partial.nc", "metrics.json")

def _remove_earlier_outputs(out_dir: Path, names: tuple[str, ...], removed: list[Path] | None = None) -> None:
    """Remove what an earlier run wrote in ``out_dir`` (its ``names`` and the figures it wrote) as a run starts
    there.

    So that a run with ``--no-figures`` leaves no figures of another
    scenario beside its results, and an interrupted or failed one no
    complete results of another beside its ``results_partial.nc``. Only
    wingwatch's figures are removed from ``figures/``: those its
    :data:`FIGURE_RECORD` names, and those an older wingwatch wrote there
    without a record, told by their names and metadata
    (:func:`~wingwatch.cli_figures.earlier_figures`); a file of the user's
    is kept whatever its name. A note says how many files were removed
    (:func:`_earlier_files`), and how many of them were an older wingwatch's,
    also under ``--quiet`` (which silences progress and tables, not the
    deletion of files); each removed is appended to ``removed`` as it goes, for a Ctrl-C's
    message (:class:`_Reached`).
    """
    recorded, older = earlier_figures(out_dir / "figures")
    earlier = [out_dir / name for name in names if (out_dir / name).is_file()] + recorded + older
    for path in earlier:
        try:
            path.unlink()
        except OSError as exc:
            raise WingwatchError(f"cannot remove {path}, written by an earlier run, before this run writes "
                                 f"{out_dir}: {exc.strerror}") from None
        if removed is not None:
            removed.append(path)
    if earlier:
        unrecorded = (f", {len(older)} of them figures of an older wingwatch that {FIGURE_RECORD} does not list "
                      "(named as its figures, and made by wingwatch as their metadata say)" if older else "")
        console.print(f"note: removed {_earlier_files(earlier, out_dir)} from {out_dir}{unrecorded}", markup=False,
                      highlight=False)


def _earlier_files(paths: Sequence[Path], out_dir: Path) -> str:
    """``3 files of an earlier run (figures, metrics.json, results.nc)``: the ``paths`` removed from ``out_dir``,
    counted and named by what of ``out_dir`` they were."""
    kinds = ", ".join(sorted({path.relative_to(out_dir).parts[0] for path in paths}))
    return f"{len(paths)} file{'' if len(paths) == 1 else 's'} of an earlier run ({kinds})"


def _run_one(scenario, out_dir: Path, quiet: bool, figures: bool, history: str):
    """Build, simulate and write one scenario's results, metrics and figures; what an earlier run wrote in
    ``out_dir`` is removed once the scenario is built (:func:`_remove_earlier_outputs`); ``history``, the command
    (:func:`command_line`), is the results' attribute ``history``.

    A Ctrl-C says what the run kept and where, and exits with code 130: while it is built, nothing; while it is
    simulated, what was simulated (:func:`_simulate`), or, stopped at once, nothing (:class:`_Reached`, which
    also says which files of an earlier run were removed); afterwards, which of its files are complete
    (:class:`_KeptOutputs`).
    """
    for name in ("results.nc", "metrics.json"):
        _check_writable(out_dir / name)
    reached = _Reached(scenario.name, out_dir)
    try:
        simulation, ds = _simulate(scenario, out_dir, quiet, figures, history, reached)
    except KeyboardInterrupt:  # one of the simulation itself ends in _simulate, with its partial results
        _exit_interrupted(f" {reached.sentence()}")
    kept = _KeptOutputs(out_dir)
    try:
        return ds, _write_outputs(scenario, simulation, ds, kept, quiet, figures, history)
    except KeyboardInterrupt:
        _exit_interrupted(f" {kept.sentence()}")


class _Reached:
    """How far :func:`_simulate` got with the scenario ``name`` into ``out_dir``: its step, and the files of an
    earlier run it removed, for the message of a Ctrl-C that ends it at once (:meth:`sentence`).

    The simulation's own Ctrl-C ends at the end of its block, with what was
    simulated (results_partial.nc); this one is any other: while the
    scenario is built, the earlier files removed, the run set up, a second
    Ctrl-C during a block, or one while results_partial.nc is written.
    """

    def __init__(self, name: str, out_dir: Path) -> None:
        self.name = name
        self.out_dir = out_dir
        self.step = "building"
        self.removed: list[Path] = []

    def sentence(self) -> str:
        """``while STEP: what was written or lost``, and the files of an earlier run removed from OUT, if any."""
        out = self.out_dir
        said = {"building": f"while building {self.name}: nothing was written to {out}",
                "removing": f"while removing the files of an earlier run from {out}, before {self.name} was "
                            f"simulated: nothing was written to it",
                "simulating": f"while simulating {self.name}, stopped at once: what was simulated is lost and "
                              f"nothing was written to {out}",
                "writing": f"while writing what was simulated of {self.name} to {out / 'results_partial.nc'}: "
                           "it was not written (what was simulated is lost)"}[self.step]
        if self.removed:
            said += f"; {_earlier_files(self.removed, out)} had been removed from {out}"
        return said


class _KeptOutputs:
    """What a run has finished writing in ``out_dir`` so far: the files complete, and the figures it draws.

    So that a Ctrl-C while results.nc is written, the metrics computed or
    the figures drawn says what it kept and where (:meth:`sentence`).
    """

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.step = "writing results.nc"
        self.files: list[Path] = []
        self.figure_jobs: list = []

    def sentence(self) -> str:
        """``while STEP: kept FILES``, or ``nothing was kept``. The figures count as kept once their PDF,
        written last, is; a figure stopped before its PDF keeps its PNG, which is named apart. Every file of
        the figures is in their :data:`FIGURE_RECORD` (:func:`~wingwatch.cli_figures.write_recorded`), for a
        later run to remove."""
        kept = [str(path) for path in self.files]
        if self.figure_jobs:
            drawn = {path.name for path in drawn_files(self.figure_jobs)}
            done = sum(f"{job.name}.pdf" in drawn for job in self.figure_jobs)
            shown = f"{done} of {len(self.figure_jobs)}" if self.step == "drawing the figures" else str(done)
            kept.append(f"{shown} figures in {self.out_dir / 'figures'}")
            if begun := [f"{job.name}.png" for job in self.figure_jobs
                         if f"{job.name}.png" in drawn and f"{job.name}.pdf" not in drawn]:
                kept[-1] += f" (and {and_listed(begun)}, whose PDF was not written)"
        if not kept:
            return f"while {self.step}: nothing was kept (the run's results are lost: run it again)"
        return f"while {self.step}: kept {and_listed(kept)}"


def _simulate(scenario, out_dir: Path, quiet: bool, figures: bool, history: str, reached: _Reached | None = None):
    """Build and simulate ``scenario`` (after removing an earlier run's outputs from ``out_dir``); the simulation
    and its results. A Ctrl-C, or an error, while it runs writes what was simulated to results_partial.nc
    (:func:`_write_partial`). ``reached`` follows the step under way and the earlier files removed."""
    reached = _Reached(scenario.name, out_dir) if reached is None else reached
    building = f"building {scenario.name} (model, graph, gains, threshold)"
    with _status(building, quiet), naming_file(scenario.source_file):
        simulation = scenario.build()
    reached.step = "removing"
    _remove_earlier_outputs(out_dir, RUN_OUTPUTS, reached.removed)
    reached.step = "simulating"
    runs = scenario.simulation.runs
    with _progress(f"{scenario.name}", quiet) as callback:
        try:
            _check_run_memory(simulation, runs, figures)
            ds = simulation.run(runs, progress=callback)
        except MemoryError as exc:
            raise SimulationError(f"the run needs more memory than is available ({exc}); raise [simulation] "
                                  "record_dt or shorten the run") from None
        except RecordMemoryError as exc:
            leader = simulation.fewer_agents_peak(lambda agents: simulation.memory_estimate(runs,
                                                                                            recorded_agents=agents))
            raise _too_large_records(exc, simulation, leader) from None
        except BatchCouplingError as exc:
            raise SimulationError(f"{exc.cause}: set [simulation] runs = 1 and "
                                  "vary seed, or run the runs as a campaign (wingwatch campaign run), whose "
                                  "batches fall back to single runs") from None
        except SimulationInterrupted as exc:
            reached.step = "writing"
            written = _write_partial(exc.partial, out_dir, quiet, history)
            _exit_interrupted(f" at t = {seconds(exc.partial.until)} of {scenario.simulation.duration:.10g} s: "
                              f"{written}")
        except SimulationError as exc:
            if exc.partial is None or exc.partial.until <= 0:
                raise
            reached.step = "writing"
            raise SimulationError(f"{exc}; {_write_partial(exc.partial, out_dir, quiet, history)}") from None
    return simulation, ds


def _write_outputs(scenario, simulation, ds, kept: _KeptOutputs, quiet: bool, figures: bool, history: str) -> dict:
    """Write the results ``ds`` of ``simulation`` to ``kept.out_dir``, then its metrics and figures, noting in
    ``kept`` each as it is complete; the metrics."""
    from wingwatch.detection import detection_metrics, detection_spread
    from wingwatch.metrics import fault_estimation_metrics, fault_estimation_spread
    from wingwatch.provenance import file_attrs
    from wingwatch.results import recorded_agents_view, write_completed_text, write_results

    out_dir = kept.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    with _status(f"writing {out_dir / 'results.nc'} ({ds.nbytes / 1e6:.3g} MB)", quiet), held_interrupt():
        written_by = file_attrs(history)  # the same facts in metrics.json
        write_results(ds.assign_attrs(written_by), out_dir / "results.nc")
        kept.files.append(out_dir / "results.nc")  # a Ctrl-C during the write stops here, results.nc kept
    kept.step = "computing the metrics"
    runs = scenario.simulation.runs
    formation = _run_zero(ds)  # every UAV's variables beside the trajectories of those recorded
    single = recorded_agents_view(formation)  # as a run of the recorded UAVs alone: metrics and figures
    flown = scenario.control.source == "flight"
    metrics = {"scenario": scenario.name, "seed": scenario.seed, "runs": runs,
               "provenance": written_by}  # results.nc's global attributes: which code wrote them, when, how
    if simulation.records_some_agents:
        metrics["recorded_agents"] = list(simulation.record_agents)
    skipped = []  # what the variables recorded ([simulation] record) leave out
    if lacking := [name for name in FAULT_METRIC_VARIABLES if name not in single]:
        skipped.append(f"the fault-estimation metrics: they need {', '.join(lacking)}")
    else:
        metrics["fault_estimation"] = fault_estimation_metrics(single, settle=SETTLE)  # run 0, as the figures
        if "run" in ds.dims:
            metrics["fault_estimation_over_runs"] = fault_estimation_spread(ds, settle=SETTLE)
    if "health" in single:  # a health monitor ran: it judged every UAV, recorded or not
        metrics["detection"] = detection_metrics(formation)  # run 0, as the fault estimation
        if "run" in ds.dims:
            metrics["detection_over_runs"] = detection_spread(ds)
    whole = []  # what needs every UAV's trajectories, left out by [simulation] record_agents
    if flown and simulation.records_some_agents:
        whole.append(f"the flight metrics and figures: they judge the formation as a whole (the separation of "
                     f"every pair of UAVs), of whose {simulation.topology.n_agents} UAVs [simulation] record_agents "
                     f"records {simulation.recorded_agent_indices.size}")
        flown = False
    metrics.update(_extra_metrics(single, flown, skipped))
    events = _event_rows(single)  # printed: the run of the metrics and figures; metrics.json: every run's
    metrics["events"] = [dict(zip(("time", "run", "agent", "kind", "detail"), row))
                         for row in _event_rows(single, every_run=True)]
    jobs = _figure_jobs(single, out_dir, flown, simulation.disturbances.wind is not None, skipped) if figures else []
    if skipped or whole:
        metrics["skipped"] = [f"{item} (not recorded)" for item in skipped] + whole
    write_completed_text(out_dir / "metrics.json", json.dumps(standard_json(metrics), indent=2, allow_nan=False))
    kept.files.append(out_dir / "metrics.json")
    kept.step, kept.figure_jobs = "drawing the figures", jobs
    written = _figures_from_file(jobs, out_dir) if jobs else []
    kept.step = "printing the summary"
    for item in skipped:
        console.print(f"note: skipped {item}, which [simulation] record leaves out", markup=False,
                      highlight=False)
    for item in whole:
        console.print(f"note: skipped {item}", markup=False, highlight=False)
    if not quiet:
        _print_summary(scenario.name, metrics, out_dir, written, events, _table_agents(single),
                       _table_agents(formation, formation=True))
    if jobs:
        _say_skipped(written.skipped)
    return metrics


def _check_run_memory(simulation, runs: int, figures: bool) -> None:
    """Refuse (SimulationError, :func:`_too_large_records`) a ``wingwatch run`` of ``runs`` runs of ``simulation``
    (with its figures or not) whose peak (:func:`command_memory`) is beyond the memory available now: run refuses
    it before simulating, and check refuses it alike."""
    try:
        check_memory(command_memory(simulation, runs, figures), f"this run ({simulation.records_phrase(runs)}), "
                     "with its results file, metrics" + (" and figures" if figures else ""))
    except RecordMemoryError as exc:
        without = figures and command_memory(simulation, runs, False).peak <= available_memory()
        leader = simulation.fewer_agents_peak(lambda agents: command_memory(simulation, runs, figures, agents))
        raise _too_large_records(exc, simulation, leader, without_figures=without) from None


def _too_large_records(exc: RecordMemoryError, simulation, leader_peak: tuple[int, int] | None,
                       without_figures: bool = False) -> SimulationError:
    """The error of records too large for the memory, with the remedies a scenario file can apply: the variables
    recorded, ``record_agents`` where ``leader_peak`` (bytes: the peak of the same estimate recording only the
    leader, and what that saves, :meth:`~wingwatch.simulate.Simulation.fewer_agents_peak`) is given, and
    ``--no-figures`` too when ``without_figures`` (the run fits without its figure processes)."""
    agents = ""
    if leader_peak is not None:
        leader = simulation.topology.labels[0]
        agents = (f"record fewer UAVs ([simulation] record_agents = [\"{leader}\", ...]: with only the leader "
                  f"{leader} recorded the run needs {leader_only_text(*leader_peak)}), ")
    return SimulationError(f"{exc.size}: raise [simulation] record_dt, record fewer variables ([simulation] "
                           f"record = [...], of {', '.join(simulation.recorded_channels())}), {agents}or lower "
                           "[simulation] runs or duration" + (", or run with --no-figures" if without_figures else ""))


def standard_json(value):
    """``value`` with what standard JSON cannot hold replaced: NaN (no value) by null, an infinity by "inf" or "-inf".

    Python's json writes NaN and Infinity, which other readers (JavaScript,
    jq, most JSON libraries) refuse; an infinite metric keeps its meaning
    (a slot error that never settles, say) as a string that
    ``float()`` reads back.

    >>> standard_json({"rmse": float("nan"), "settle": [float("inf"), -float("inf"), 1.5], "agent": "F1"})
    {'rmse': None, 'settle': ['inf', '-inf', 1.5], 'agent': 'F1'}
    """
    if isinstance(value, dict):
        return {key: standard_json(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [standard_json(item) for item in value]
    if isinstance(value, float):
        if value != value:
            return None
        if value in (float("inf"), -float("inf")):
            return "inf" if value > 0 else "-inf"
    return value


def _extra_metrics(ds, flown: bool, skipped: list[str]) -> dict:
    """Metrics of optional layers (flight, when ``flown``); one that needs an unrecorded variable is added to
    ``skipped`` instead."""
    if not flown:
        return {}
    from wingwatch.flight.metrics import FLIGHT_METRIC_VARIABLES, flight_metrics

    lacking = [name for name in FLIGHT_METRIC_VARIABLES if name not in ds]
    if "u_cmd" not in ds and "u" not in ds:
        lacking.append("u_cmd or u")
    if lacking:
        skipped.append(f"the flight metrics: they need {', '.join(lacking)}")
        return {}
    return {"flight": flight_metrics(ds)}


#: The variables the fault-estimation metrics read (``f_equivalent`` too, where recorded).
FAULT_METRIC_VARIABLES = ("f", "f_hat")


def _run_zero(ds):
    """The first run of a batch's results (that of the metrics and figures), or the results of one run."""
    return ds.isel(run=0) if "run" in ds.dims else ds


def _figure_jobs(ds, out_dir: Path, flown: bool, wind: bool, skipped: list[str]) -> list:
    """The figures of the results ``ds`` (``flown``: with the flight layer's; ``wind``: those of a case with
    wind, whether or not its speed was recorded) whose variables it holds; the others are named in ``skipped``."""
    from wingwatch.plots import drawable_jobs, left_out_notes, run_figure_jobs

    jobs = run_figure_jobs(ds, "run", out_dir / "figures", wind=wind)
    if flown:
        from wingwatch.flight.plots import flight_figure_jobs

        jobs += flight_figure_jobs("run", out_dir / "figures", dataset=ds)
    drawable, left_out = drawable_jobs(jobs, {"run": ds})
    skipped += left_out_notes(left_out)
    return drawable


def _figures_from_file(jobs: list, out_dir: Path):
    """Draw ``jobs`` from the results written to ``out_dir``/results.nc, which each figure reads for what it draws
    (its run 0, as the metrics)."""
    from wingwatch.results import open_results, recorded_agents_view

    with open_results(out_dir / "results.nc") as stored:
        return write_recorded(jobs, {"run": recorded_agents_view(_run_zero(stored))}, _figure_workers())


#: Most processes drawing a command's figures (each holds matplotlib and the figures' data, about 0.2 GB).
MAX_FIGURE_PROCESSES = 8

#: Bytes a process drawing figures holds at its peak: Python, matplotlib and xarray, and the data of the figure
#: it draws, read from the results file (the UAVs shown); measured by benchmarks/bench_memory.py.
FIGURE_PROCESS_BYTES = 300 * 10**6

#: Bytes netCDF holds besides the arrays it writes in C order (28 MB for a 192 MB array; benchmarks/bench_memory.py).
WRITE_BUFFER_BYTES = 64 * 2**20

#: Arrays of one run's records of one channel (times UAVs) that the flight metrics hold at once: the slot errors,
#: their squares and masks, the control's deviations.
FLIGHT_METRIC_ARRAYS = 6


def command_memory(simulation, runs: int, figures: bool, recorded_agents: int | None = None):
    """What ``wingwatch run`` of ``simulation`` holds at its peak (:class:`~wingwatch.memory.MemoryEstimate`).

    The run's own (:meth:`~wingwatch.simulate.Simulation.memory_estimate`),
    whose records the command holds to the end, and besides them: what
    writing results.nc takes (netCDF's buffers, and for a batch a C-ordered
    copy of each variable in turn: a batch's are run-major views of
    time-major records), the metrics' arrays (:func:`_metric_bytes`), and,
    with ``figures``, the processes drawing them. ``recorded_agents``: how
    many UAVs the records hold (default: those of ``record_agents``).
    """
    run = simulation.memory_estimate(runs, recorded_agents=recorded_agents)
    largest = max(run.variables.values(), default=0) if runs > 1 else 0
    working = {"writing results.nc": WRITE_BUFFER_BYTES + largest,
               "metrics": _metric_bytes(simulation, runs, recorded_agents)}
    if figures:
        working["figure processes"] = _figure_workers() * FIGURE_PROCESS_BYTES
    return run.with_working(working)


def _metric_bytes(simulation, runs: int, recorded_agents: int | None = None) -> int:
    """Bytes the metrics of ``runs`` runs of ``simulation`` hold besides the results: of a batch, run 0's f and
    f_hat copied in time order (those of one run, and of a whole batch, are read as stored); with the flight
    layer, its metrics' arrays (``FLIGHT_METRIC_ARRAYS``). ``recorded_agents`` as for :func:`command_memory`."""
    agents = simulation.recorded_agent_indices.size if recorded_agents is None else recorded_agents
    channel = 8 * simulation.n_records * agents  # one channel of one run's records
    recorded = simulation.recorded_channels()
    fault = 2 * channel * simulation.estimator.model.n_faults if runs > 1 else 0
    return fault + (FLIGHT_METRIC_ARRAYS * channel if "pos_x" in recorded else 0)


def _figure_workers() -> int:
    """Processes drawing a command's figures: one per core, at most ``MAX_FIGURE_PROCESSES``."""
    from wingwatch.machine import available_cores

    return min(available_cores(), MAX_FIGURE_PROCESSES)


def _event_rows(ds, every_run: bool = False) -> list[tuple]:
    """(time, run, agent, kind, detail) of the events of the run ``ds`` holds (its run coordinate: run 0 of a
    batch, as the metrics and figures), or of every run; agent is a UAV's label or ``formation``."""
    if "event_time" not in ds or ds["event_time"].size == 0:
        return []
    runs = ds["event_run"].values
    chosen = int(ds["run"]) if "run" in ds.coords and ds["run"].ndim == 0 else int(runs[0])
    rows = zip(ds["event_time"].values, runs, ds["event_agent"].values.astype(str),
               ds["event_kind"].values.astype(str), ds["event_detail"].values.astype(str))
    return [(float(t), int(r), a, k, d) for t, r, a, k, d in rows if every_run or r == chosen]


#: The fault-estimation table's columns: heading, metric, number format. The relative error is
#: relative_mean_error_pct, the size of the bias ``mean e_f`` beside it (|mean e_f|, never signed) in % of max|f|,
#: headed by its definition as the campaign figures label it (docs/metrics.md).
FAULT_COLUMNS = (("RMSE", "rmse", ".4g"), ("max |e_f|", "max_abs_error", ".4g"), ("mean e_f", "mean_error", "+.3g"),
                 ("|mean e_f| / max|f| [%]", "relative_mean_error_pct", ".3g"),
                 ("t_conv [s]", "convergence_time", ".4g"))


def _fault_table(name: str, metrics: dict, agents: list[str] | None = None) -> Table:
    """The fault-estimation metrics of run 0, or their mean ± standard deviation over the runs of a batch.

    ``agents``: the UAVs listed (default all; :func:`_table_agents`).
    """
    spread = metrics.get("fault_estimation_over_runs")
    per_agent = spread or metrics["fault_estimation"]
    shown = list(per_agent) if agents is None else agents
    notes = ([f"mean ± standard deviation over {metrics['runs']} runs"] if spread else []) + (
        [f"{len(shown)} of {len(per_agent)} UAVs, those of the figures; every UAV in metrics.json"]
        if len(shown) < len(per_agent) else [])
    departed = sorted({event["agent"] for event in metrics.get("events", []) if event["kind"] == "departure"})
    if departed:
        notes.append(f"the windows of {', '.join(departed)} end at their departure (-: it left before its window "
                     "began)")
    table = Table(title="\n".join([f"{name}: fault estimation (window: onset + {SETTLE:g} s to end)", *notes]))
    for column in ("agent", "fault") + tuple(heading for heading, _, _ in FAULT_COLUMNS):
        table.add_column(escape(column), justify="right", overflow="fold")  # a number is never cut short
    for agent in shown:
        for fault, values in per_agent[agent].items():
            cells = [_spread_cell(values[key], form, metrics["runs"]) if spread else _value_cell(values[key], form)
                     for _, key, form in FAULT_COLUMNS]
            table.add_row(escape(agent), escape(fault), *cells)
    return table


def _detection_table(name: str, metrics: dict, agents: list[str] | None = None) -> Table:
    """The detection metrics of run 0 (:func:`wingwatch.detection.detection_metrics`), a row per UAV: the delay,
    and of it the time the crosstalk rule held the detection back (``held``, ``crosstalk_hold``; "-" in the
    metrics of a wingwatch before it).

    ``agents``: the UAVs listed (default all; :func:`_table_agents` of the whole formation). The counts of the
    caption are of every UAV, as the health monitor judges every one, those [simulation] record_agents leaves
    out too (``metrics["recorded_agents"]``): the caption says so, and how many UAVs the table lists when it
    lists fewer.
    """
    per_agent = metrics["detection"]["agents"]
    shown = list(per_agent) if agents is None else agents
    lines = [f"{name}: fault detection (run 0)", _detection_counts(metrics["detection"]["formation"])]
    if "detection_over_runs" in metrics:
        runs = metrics["detection_over_runs"]["runs"]
        totals = {key: sum(run["formation"][key] for run in runs) for key in runs[0]["formation"]}
        lines.append(f"over the {len(runs)} runs: {_detection_counts(totals)}; every run's in metrics.json")
    unrecorded = [agent for agent in per_agent if agent not in metrics.get("recorded_agents", per_agent)]
    if unrecorded:
        lines.append(escape(f"rows and counts of every UAV: the health monitor judges {listed(unrecorded)} "
                            "too, whose trajectories [simulation] record_agents leaves out"))
    if len(shown) < len(per_agent):
        lines.append(f"{len(shown)} of {len(per_agent)} UAVs listed; every UAV in metrics.json")
    table = Table(title="\n".join(lines))
    for column in ("agent", "delay [s]", "held [s]", "isolated", "wrong isolations", "false alarms",
                   "first false alarm [s]"):
        table.add_column(escape(column), justify="right", overflow="fold")
    for agent in shown:
        values = per_agent[agent]
        delay = (_value_cell(values["detection_delay"], ".3g") if values["detected"]
                 else "missed" if values["faulty"] else "-")
        table.add_row(escape(agent), delay, _value_cell(values.get("crosstalk_hold"), ".3g"),
                      "yes" if values["isolated"] else "-", str(values["wrong_isolations"]),
                      str(values["false_alarms"]), _value_cell(values["first_false_alarm"], ".4g"))
    return table


def _detection_counts(formation: dict) -> str:
    """The formation's detection counts in words: missed of faulty, false alarms, wrong isolations."""
    return (f"{formation['missed_detections']} of {formation['faulty_agents']} faulty UAVs missed, "
            f"{formation['false_alarms']} false alarms, {formation['wrong_isolations']} wrong isolations")


def _table_agents(ds, formation: bool = False) -> list[str]:
    """The UAVs a printed table lists: those the figures draw (:func:`wingwatch.plots.shown_agents`: all of
    up to 12, else the leader and those with a fault, a departure or an event first, then by index); a
    formation of 10,000 printed 10,000 rows. With ``formation``, chosen so from every UAV, those whose
    trajectories [simulation] record_agents leaves out too (:func:`~wingwatch.results.formation_view`): the
    detection table's, whose metrics are of every UAV."""
    from wingwatch.plots import shown_agents
    from wingwatch.results import formation_view

    return shown_agents(formation_view(ds) if formation else ds)


def _value_cell(value: float, form: str) -> str:
    """One run's metric, "-" where it has none (NaN: a relative error of a fault-free UAV), as the batch table."""
    return "-" if value is None or value != value else f"{value:{form}}"


def _spread_cell(statistics: dict, form: str, runs: int) -> str:
    """Mean ± standard deviation (the value alone where one run has one), and over how many of the runs when
    the metric has no value in some."""
    if not statistics["runs"]:
        return "-"
    cell = f"{statistics['mean']:{form}}" + (f" ± {statistics['std']:.2g}" if statistics["runs"] > 1 else "")
    return cell if statistics["runs"] == runs else f"{cell} ({statistics['runs']}/{runs} runs)"


def _print_summary(name: str, metrics: dict, out_dir: Path, figures: list[Path], events=(),
                   agents: list[str] | None = None, detection_agents: list[str] | None = None) -> None:
    """Print the tables of a run's ``metrics`` (fault estimation of ``agents``, detection of ``detection_agents``,
    the ``events``) and what it wrote to ``out_dir``."""
    name = escape(name)
    if "fault_estimation" in metrics:
        Console().print(_fault_table(name, metrics, agents))
    if "detection" in metrics:
        Console().print(_detection_table(name, metrics, detection_agents))
    if events:
        others = "; every run's in metrics.json and results.nc" if metrics.get("runs", 1) > 1 else ""
        listing = Table(title=f"{name}: events (run {events[0][1]}{others})")
        for column in ("t [s]", "UAV", "event", "detail"):
            listing.add_column(escape(column), justify="left", overflow="fold")
        for time, _, agent, kind, detail in events:
            listing.add_row(f"{time:.6g}", *map(escape, (agent, kind, detail)))
        Console().print(listing)
    written = f" and {len(figures)} figure files" if figures else ""
    console.print(f"wrote {out_dir / 'results.nc'}, {out_dir / 'metrics.json'}{written}", markup=False)


def _say_skipped(skipped: Sequence[str]) -> None:
    """Name, once, the figures a writer left out, as no panel of theirs draws data
    (:attr:`wingwatch.plots.FigureFiles.skipped`); also under ``--quiet``, which silences progress and tables,
    not the notice of what was not written."""
    if skipped:
        console.print(f"figures not written, as no panel of theirs draws data: {', '.join(skipped)}",
                      markup=False)


#: Seeds per case of the campaign that ``wingwatch run paper`` runs by default.
PAPER_SEEDS = 100


@app.command()
def run(
    ctx: typer.Context,
    scenario: Annotated[str, typer.Argument(
        help="scenario TOML file, a built-in name, or 'paper' for both paper cases")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output directory")] = Path("out"),
    seed: Annotated[Optional[int], typer.Option(help="override the scenario's seed")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress bars or tables")] = False,
    figures: Annotated[bool, typer.Option("--figures/--no-figures", help="write PNG and PDF figures")] = True,
    seeds: Annotated[Optional[int], typer.Option(
        help=f"for 'paper' only: also run this many seeds of both cases as a campaign and quote mean and spread "
             f"in comparison.md (0: skip; default {PAPER_SEEDS})", min=0, show_default=False)] = None,
    figure_size: FigureSizeOption = "page",
    dpi: DpiOption = 300.0,
    titles: TitlesOption = True,
) -> None:
    """Simulate a scenario and write results.nc, metrics.json and figures to OUT."""
    # a Ctrl-C before the scenario is built (importing, reading it) finds nothing written; those of paper, and of
    # a run once built, say what they kept themselves
    reading = "" if scenario == "paper" else f" while reading {scenario}: nothing was written to {out}"
    with _user_errors(reading) as show_once, figure_options(figures, figure_size, dpi, titles):
        _check_seed(seed)
        if scenario == "paper":
            _run_paper(out, seed, quiet, figures, PAPER_SEEDS if seeds is None else seeds, show_once,
                       command_line(ctx))
            return
        if seeds is not None:
            raise WingwatchError(f"--seeds is for 'wingwatch run paper' only, not {scenario!r}: for several "
                                 "seeds of a scenario set [simulation] runs = N (one batch, run r drawing from "
                                 "the streams (seed, r)), or run it as a campaign (wingwatch campaign run)")
        loaded = _scenario_for(scenario, "run")
        if seed is not None:
            with naming_file(loaded.source_file):
                loaded = loaded.with_overrides(seed=seed)
        _run_one(loaded, out, quiet, figures, command_line(ctx))


def _check_seed(seed: Optional[int]) -> None:
    """Refuse (WingwatchError naming ``--seed``) a seed no scenario takes (the field ``seed``'s bounds), before
    the scenario file, which is not to blame, is read."""
    from pydantic import TypeAdapter, ValidationError

    from wingwatch.scenario import Scenario

    if seed is None:
        return
    try:
        TypeAdapter(Annotated[int, Scenario.model_fields["seed"]]).validate_python(seed)
    except ValidationError as exc:
        raise WingwatchError(f"--seed {seed}: {exc.errors()[0]['msg']} (a scenario's seed is an integer from 0 "
                             "to 2**63 - 1)") from None


def _scenario_for(scenario: str, command: str):
    """``load_scenario(scenario)`` for the ``command`` (``run`` or ``check``); when no such file or built-in
    scenario exists, the error of ``run`` also names ``paper``, which ``run`` (and only ``run``) takes as well,
    and that of ``check paper`` says what ``paper`` is and which scenarios ``check`` takes instead."""
    from wingwatch.scenario import load_scenario

    try:
        loaded = load_scenario(scenario)
    except InputFileMissingError as exc:
        if command == "run":
            note = ", nor 'paper' (both of the paper's cases, which 'wingwatch run paper' runs)"
        elif scenario == "paper":
            note = ("; 'paper' is the study of 'wingwatch run paper' (both of the paper's cases), not a scenario: "
                    "check one of its cases, paper_no_wind or paper_wind")
        else:
            raise
        raise InputFileMissingError(f"{exc}{note}") from None
    _note_if_empty(loaded)
    return loaded


def _note_if_empty(scenario) -> None:
    """A note (stderr, also under ``--quiet``) that ``scenario``'s file gives no key, so that every setting is
    its default: a file saved empty by mistake passed ``check`` and ran the 400 s default without a word."""
    import tomllib

    if not scenario.source_file or tomllib.loads(scenario.source_text):
        return
    console.print(f"note: {scenario.source_file} gives no setting (it is empty, or comments only): every setting "
                  f"is its default, a {scenario.simulation.duration:g} s run at dt = {scenario.simulation.dt:g} s "
                  "(docs/scenarios.md)", markup=False, highlight=False)


def _run_paper(out: Path, seed: Optional[int], quiet: bool, figures: bool, seeds: int,
               show_once: Callable[..., None], history: str) -> None:
    """Both paper cases, the comparison figures, a campaign over seeds, and comparison.md.

    ``show_once`` displays the warnings of the campaign's batches (those of
    :func:`_user_errors`); ``history``, the command, goes into every file written.
    """
    from wingwatch.estimator import ErrorSystem
    from wingwatch.provenance import file_attrs
    from wingwatch.report import paper_comparison, render_comparison
    from wingwatch.results import write_completed_text
    from wingwatch.scenario import load_scenario

    _check_writable(out / "comparison.md")
    campaign = _paper_campaign(seeds) if seeds else None  # read once: checked now, run after the cases
    if campaign is not None:
        _check_paper_campaign(out / "campaign", campaign)
    _remove_earlier_outputs(out, ("comparison.md",))  # the campaign's stay: a later run finishes it
    datasets = {}
    scenarios = {}
    for case in ("no_wind", "wind"):
        scenario = load_scenario(f"paper_{case}")
        if seed is not None:
            scenario = scenario.with_overrides(seed=seed)
        scenarios[case] = scenario
        # per-case figures are written once, below, with _no_wind / _wind suffixes
        ds, _ = _run_one(scenario, out / case, quiet, figures=False, history=history)
        datasets[case] = _run_zero(ds)
    if figures:
        _say_skipped(_paper_figures(out).skipped)
    simulation = scenarios["wind"].build()
    errors = ErrorSystem(simulation.estimator, simulation.topology)
    flight_rows = _flight_rows(datasets, simulation) if "pos_x" in datasets["wind"] else None
    rows = paper_comparison(datasets["no_wind"], datasets["wind"], errors, flight_rows,
                            wind_field=simulation.disturbances.wind)
    rows += _designed_gain_rows(scenarios)
    if campaign is not None:
        rows += _paper_seed_rows(out / "campaign", campaign, quiet, show_once, history)
    header = (f"Both cases from the built-in scenarios `paper_no_wind` and `paper_wind`, seed "
              f"{scenarios['wind'].seed}, dt = {scenarios['wind'].simulation.dt} s, "
              f"{scenarios['wind'].simulation.duration:g} s, recorded every {scenarios['wind'].simulation.record_dt:g} "
              "s (the metrics are computed on the records: docs/metrics.md, \"Metrics are computed on the records\"). "
              "Our numbers are one random draw"
              + (f", except in the rows marked \"over seeds\" ({seeds} seeds of each case: runs 0..{seeds - 1} of "
                 f"campaigns/paper_wind_seeds with its own seed {campaign.scenario.seed}, also when "
                 "--seed is given)"
                 if seeds else "")
              + "; definitions in docs/metrics.md.")
    write_completed_text(out / "comparison.md", render_comparison(rows, header, file_attrs(history)))
    if not quiet:
        console.print(f"wrote {out / 'comparison.md'}", markup=False)


def _paper_figures(out: Path):
    """The paper's figures of both cases, read from their results files in ``out`` by each figure; the files
    written (:class:`~wingwatch.plots.FigureFiles`)."""
    from wingwatch.plots import paper_figure_jobs
    from wingwatch.results import open_results

    with open_results(out / "no_wind" / "results.nc") as without, open_results(out / "wind" / "results.nc") as wind:
        cases = {"without": _run_zero(without), "with": _run_zero(wind)}
        jobs = paper_figure_jobs(cases["without"], cases["with"], out / "figures")
        if "pos_x" in cases["with"]:
            from wingwatch.flight.plots import flight_figure_jobs

            jobs += flight_figure_jobs("without", out / "no_wind" / "figures", dataset=cases["without"])
            jobs += flight_figure_jobs("with", out / "wind" / "figures", dataset=cases["with"])
        return write_recorded(jobs, cases, _figure_workers())


def _designed_gain_rows(scenarios: dict):
    """Both paper cases again with gains from our LMI design instead of eq. 30 (same seed)."""
    from wingwatch.metrics import fault_estimation_metrics
    from wingwatch.report import ComparisonRow

    from wingwatch.estimator import ErrorSystem

    values = {}
    for case, scenario in scenarios.items():
        simulation = scenario.with_overrides(estimator={"gains": "design"}, health=None).build()
        values[case] = fault_estimation_metrics(simulation.run())["F1"]["f1"]
    dc_designed = abs(ErrorSystem(simulation.estimator, simulation.topology).dc_gain()[0, 0])
    return [ComparisonRow(
        "F1 average fault estimation error with wingwatch's LMI gains (ours only)", "0.26 % / 0.51 %",
        f"{values['no_wind']['relative_mean_error_pct']:.3g} % / {values['wind']['relative_mean_error_pct']:.3g} % "
        f"(signed mean, no wind / wind); {values['no_wind']['relative_mean_abs_error_pct']:.3g} % / "
        f"{values['wind']['relative_mean_abs_error_pct']:.3g} % (mean |e_f|)",
        "as the rows above, same seed, gains from `wingwatch design` defaults (docs/design.md) instead of eq. 30",
        f"the designed estimator's DC gain from d to e_f is {dc_designed:.2g} (printed gains: 0.20)")]


def _paper_campaign(seeds: int):
    """campaigns/paper_wind_seeds with ``seeds`` runs per case (:meth:`~wingwatch.campaign.config.Campaign.with_runs`
    as ``--seeds``); its stored text says so (runs, and the seeds of its description)."""
    from wingwatch.campaign import load_campaign

    shipped = load_campaign("paper_wind_seeds")
    campaign = shipped.with_runs(seeds, "--seeds")
    before, after = f"{shipped.config.runs} seeds", f"{seeds} seeds"
    campaign.config = campaign.config.model_copy(
        update={"description": shipped.config.description.replace(before, after)})
    campaign.source_text = campaign.source_text.replace(f'{before}"', f'{after}"')  # the description's
    return campaign


def _check_paper_campaign(out: Path, campaign) -> None:
    """Refuse, before anything is simulated, the paper campaign (:func:`_paper_campaign`) if it cannot go on in
    ``out`` (ScenarioError).

    ``run paper`` finishes the campaign it finds there (it resumes it): the
    same command again, after an interruption or with more ``--seeds``,
    runs only what is missing. Fewer seeds than stored are refused. The
    batch files are not opened here: :func:`run_campaign` reads them once,
    when it runs the campaign (:meth:`CampaignStore.check_manifest`).
    """
    from wingwatch.campaign.plan import plan_campaign
    from wingwatch.campaign.store import CampaignStore

    seeds = campaign.config.runs
    store = CampaignStore(out)
    try:
        store.check_manifest(plan_campaign(campaign), resume=True)
    except ScenarioError:
        stored = len(store.manifest().get("runs", [])) if store.manifest_path.exists() else 0
        if stored <= seeds:
            raise
        raise ScenarioError(f"{out} holds the seed campaign of {stored} seeds of each case, more than --seeds "
                            f"{seeds}: give --seeds {stored} or more (the same command again keeps them), or "
                            "another --out") from None


def _paper_seed_rows(out: Path, campaign, quiet: bool, show_once: Callable[..., None], history: str):
    """Run (or finish: runs already in ``out`` are kept) the paper campaign (:func:`_paper_campaign`); its
    comparison rows.

    The warnings its batches recorded are shown with ``show_once`` after the progress bar; ``history`` is the
    command.
    """
    from wingwatch.campaign import load_campaign_results, run_campaign
    from wingwatch.campaign.summary import paper_campaign_rows, summarize

    try:
        # the progress display stops before the lines below
        with _progress(f"paper_wind_seeds ({2 * campaign.config.runs} runs)", quiet) as callback:
            report = run_campaign(campaign, out, resume=True, progress=None if callback is None else
                                  (lambda done, total, failed: callback(done / total)),
                                  on_warning=lambda raised: show_once(raised.message), history=history)
    except KeyboardInterrupt:
        _exit_interrupted(f": the campaign's finished batches are in {out} and both cases' results are written; "
                          "the same command again finishes the campaign")
    except ResultsWriteError as exc:
        raise ResultsWriteError(f"{exc}; once there is room, the same command again finishes the campaign",
                                exc.path) from None
    _print_batch_warnings(report, show_once)
    results = load_campaign_results(out)
    return paper_campaign_rows(summarize(results), beside_single_run=True, results=results)


def _flight_rows(datasets, simulation):
    """The control-input rows of the two flown cases; ``simulation``, the case with wind, gives its wind's
    direction and the leader's path."""
    from wingwatch.flight.metrics import paper_control_rows

    return paper_control_rows(datasets["no_wind"], datasets["wind"], simulation.disturbances.wind.direction_deg,
                              simulation.control.config.leader_path)


def _failure_counts(simulation) -> str:
    """The faults a simulation was built with (switched-off ones left out), by kind, as one phrase."""
    additive = sum(len(items) for items in simulation.faults.faults.values())
    actuator = sum(len(items) for items in simulation.actuator_failures.values())
    return (f"{additive} additive fault(s), {actuator} actuator failure(s), "
            f"{len(simulation.communication)} communication failure(s)")


@app.command()
def check(scenario: Annotated[str, typer.Argument(help="scenario TOML file or built-in name")]) -> None:
    """Validate a scenario file (and build everything it names) without running it."""
    with _user_errors():
        loaded = _scenario_for(scenario, "check")
        with naming_file(loaded.source_file):
            simulation = loaded.build()
        _check_run_memory(simulation, loaded.simulation.runs, figures=True)  # as run (with figures) refuses it
    model = simulation.estimator.model
    report.print(f"[green]ok[/]: {escape(loaded.name)}: {simulation.topology.n_agents} agents, "
                 f"{_failure_counts(simulation)}, {simulation.duration:g} s at dt = {simulation.dt:g} s")
    report.print(str(model.structure()), markup=False)
    runs = loaded.simulation.runs
    report.print(f"memory: wingwatch run ({simulation.records_phrase(runs)}) needs "
                 f"{command_memory(simulation, runs, True).describe()}; {memory_limit()} now", markup=False)
    from wingwatch.metrics import late_windows

    late = late_windows(simulation.fault_onsets(), SETTLE, simulation.last_record_time(),
                        list(simulation.topology.labels))
    from wingwatch.presets import has_printed_gain_matrices

    # other degenerate gains were warned of when the simulation was built (DegenerateGainWarning), shown above
    told = simulation.estimator.warnings_ if has_printed_gain_matrices(simulation.estimator.gains) else ()
    for message in [*told, late]:
        if message:
            _warn(message)


@app.command("list")
def list_builtins() -> None:
    """List the built-in scenarios and campaigns, each with its description."""
    from wingwatch.tomlfiles import packaged_file, packaged_names

    for folder, kind, use in (("scenarios", "scenario", "for run and check; run also takes 'paper', both of the "
                               "paper's cases"),
                              ("campaigns", "campaign", "for campaign run and campaign check")):
        names = packaged_names(folder)
        report.print(f"built-in {folder} ({use}):", markup=False, highlight=False)
        width = max(map(len, names), default=0)
        for name in names:
            report.print(f"  {name:<{width}}  {_description(packaged_file(folder, name, kind))}", markup=False,
                         highlight=False)


def _description(path: Path) -> str:
    """The one-line description of the shipped TOML file ``path``: its ``description``, else its first comment."""
    import tomllib

    text = path.read_text(encoding="utf-8")
    comments = [line.lstrip("#").strip() for line in text.splitlines() if line.startswith("#")]
    return tomllib.loads(text).get("description") or next(iter(comments), "")


def _register_optional_commands() -> None:
    """Commands contributed by other modules (design, flight, campaign), when present."""
    import importlib

    for module_name in ("wingwatch.cli_design", "wingwatch.cli_flight", "wingwatch.cli_campaign"):
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        module.register(app)


_register_optional_commands()

