"""``wingwatch campaign``: run, check and summarize Monte Carlo campaigns (see docs/campaigns.md)."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from wingwatch.cli_figures import DpiOption, FigureSizeOption, TitlesOption, figure_options, write_recorded

__all__ = ["register"]

campaign_app = typer.Typer(no_args_is_help=True, add_completion=False,
                           help="Monte Carlo campaigns over seeds and parameters, locally or on a Dask cluster.")


def register(app: typer.Typer) -> None:
    """Add the ``campaign`` command group to the ``wingwatch`` app."""
    app.add_typer(campaign_app, name="campaign")


@contextmanager
def _runs_progress(quiet: bool):
    """A progress bar over runs (done / total, rate, failed, time left); yields the campaign's progress callback.

    Runs finished before (on resume) do not count towards the rate.
    """
    from rich.progress import (BarColumn, MofNCompleteColumn, ProgressColumn, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)
    from rich.text import Text

    from wingwatch.cli import _progress_display

    class RateColumn(ProgressColumn):
        def render(self, task):
            speed = task.finished_speed or task.speed
            return Text("  -  runs/s" if speed is None else f"{speed:6.1f} runs/s")

    with _progress_display(quiet, TextColumn("[bold]runs"), BarColumn(), MofNCompleteColumn(), RateColumn(),
                           TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(), TextColumn("left"),
                           TimeRemainingColumn()) as show:
        if show is None:
            yield None
            return
        before = None

        def update(done: int, total: int, failed: int) -> None:
            nonlocal before
            if before is None:
                before = done
            show(done - before, total - before, failed=failed)

        yield update


#: The campaign argument of the commands that read a campaign file.
CampaignArgument = Annotated[str, typer.Argument(help="campaign TOML file (or a built-in campaign name)")]


#: How the messages of ``campaign run`` name run_campaign's cluster arguments: by the command's options.
RUN_OPTION_NAMES = {"workers": "--workers", "scheduler": "--scheduler", "start_method": "--start-method"}


@campaign_app.command("run")
def run_command(
    ctx: typer.Context,
    file: CampaignArgument,
    out: Annotated[Path, typer.Option("--out", "-o", help="results directory")],
    workers: Annotated[Optional[int], typer.Option(help="worker processes of the local cluster "
                                                   "(default: one per core)")] = None,
    scheduler: Annotated[Optional[str], typer.Option(help="address of an existing Dask scheduler, "
                                                     "e.g. tcp://host:8786 (or host:8786)")] = None,
    runs: Annotated[Optional[int], typer.Option("--runs", min=1, show_default=False, help=(
        "runs per sweep point instead of the file's runs: runs first_run .. first_run + N - 1, each the run of "
        "that index in the file's campaign (default: the file's)"))] = None,
    batch_size: Annotated[Optional[int], typer.Option("--batch-size", min=1, help="runs per batch")] = None,
    start_method: Annotated[str, typer.Option("--start-method", help="how the local cluster starts its workers: "
                                              "auto (fork where safe, else spawn), fork, forkserver or spawn")
                            ] = "auto",
    resume: Annotated[bool, typer.Option("--resume", help="finish a campaign started in OUT")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress bar")] = False,
) -> None:
    """Run a campaign; every finished batch is written to OUT at once."""
    from wingwatch.cli import _user_errors, console, _print_batch_warnings

    with _user_errors() as show_once:
        try:  # from the imports on (seconds on a busy machine): a Ctrl-C says what is saved, whenever it comes
            report = _run_campaign(ctx, file, out, workers, scheduler, runs, batch_size, start_method, resume,
                                   quiet, show_once)
            _print_batch_warnings(report, show_once)
            if not quiet:
                _print_closing(report, out)
        except KeyboardInterrupt:
            console.print(_interrupted_line(ctx, out), highlight=False)
            raise typer.Exit(code=130) from None


def _print_closing(report, out: Path) -> None:
    """The closing lines of ``campaign run`` into ``out``: what ``report`` (a CampaignReport) says was run, or that
    nothing was to run, the failures, and where the results are."""
    from wingwatch.cli import console

    if report.runs_done == 0 and report.runs_skipped == report.runs_total:
        failed = f" ({report.runs_failed_before} of them failed)" if report.runs_failed_before else ""
        console.print(f"nothing to run: all {report.runs_total} runs already have results in {out}{failed}; "
                      f"statistics: wingwatch campaign summarize {out}", markup=False)
        return
    batches = f"{report.batches} batch{'' if report.batches == 1 else 'es'}"
    failed_in_all = report.runs_failed + report.runs_failed_before
    failed = (f"{report.runs_failed} failed" if failed_in_all == report.runs_failed else
              f"{report.runs_failed} failed in this call, {failed_in_all} in all")
    console.print(f"{report.runs_done} runs in {batches} of up to {report.largest_batch} on "
                  f"{report.workers} worker(s){_started(report)} in {report.compute_seconds:.1f} s "
                  f"(+ {report.startup_seconds:.1f} s start-up); {report.runs_skipped} already done; {failed}")
    if failed_in_all:
        _print_failures(out)
    console.print(f"results in {out}; statistics: wingwatch campaign summarize {out}", markup=False)


def _run_campaign(ctx: typer.Context, file: str, out: Path, workers: Optional[int], scheduler: Optional[str],
                  runs: Optional[int], batch_size: Optional[int], start_method: str, resume: bool, quiet: bool,
                  show_once):
    """What ``campaign run`` does inside its error display ``show_once`` (:func:`wingwatch.cli._user_errors`):
    check the options and OUT, read FILE (with ``runs`` runs per point when given), and run the campaign under a
    progress bar, saying when a resume extends the campaign stored in OUT once run_campaign's checks have passed
    (a note before a refusal misled); its report."""
    from wingwatch.campaign import load_campaign, run_campaign
    from wingwatch.campaign.cluster import check_connection
    from wingwatch.campaign.store import check_results_directory
    from wingwatch.cli import command_line
    from wingwatch.errors import ResultsWriteError

    check_connection(workers, scheduler, None, start_method, names=RUN_OPTION_NAMES)  # named by the options
    check_results_directory(out)  # before the campaign's warnings
    campaign = load_campaign(file)
    if runs is not None:
        campaign = campaign.with_runs(runs)
    note = (lambda: _note_extension(out, campaign)) if resume else None
    try:
        with _runs_progress(quiet) as update:  # stopped before the lines that follow its last line
            return run_campaign(campaign, out, workers=workers, scheduler=scheduler, start_method=start_method,
                                batch_size=batch_size, resume=resume, progress=update,
                                on_warning=lambda raised: show_once(raised.message), history=command_line(ctx),
                                on_checked=note)
    except ResultsWriteError as exc:
        raise ResultsWriteError(f"{exc}; once there is room, finish with: {_resume_command(ctx)}", exc.path) from None


def _note_extension(out: Path, campaign) -> None:
    """A ``note:`` line when resuming ``campaign`` in ``out`` adds runs to those of the campaign stored there (a
    larger ``--runs`` or ``runs``, or no ``--runs`` after a shorter try with it): the extension is what was asked
    for, but the runs to do are more than the interrupted call's. Called once run_campaign's checks have passed
    (``on_checked``): a resume they refuse says only why."""
    from wingwatch.campaign.store import CampaignStore
    from wingwatch.cli import console

    from wingwatch.errors import WingwatchError

    store = CampaignStore(out)
    try:
        stored = store.manifest()["runs"] if store.manifest_path.exists() else []
    except WingwatchError:
        return  # run_campaign says what is wrong with the manifest
    first, runs = campaign.config.first_run, campaign.config.runs
    if not stored or len(stored) >= runs or not set(stored) <= set(range(first, first + runs)):
        return  # nothing stored, nothing added, or a refused resume (run_campaign says why)
    given = f"{campaign.runs_given_by} {runs}" if campaign.runs_given_by else f"the campaign file's runs = {runs}"
    console.print(f"note: {given} extends the campaign in {out} from {len(stored)} to {runs} runs per sweep point; "
                  f"to finish it as it was, give --runs {len(stored)}", markup=False, highlight=False)


def _interrupted_line(ctx: typer.Context, out: Path) -> str:
    """What the interrupted ``campaign run`` of ``ctx`` kept, counted from the batch files in ``out`` (those of this
    call are the progress bar's count), and the command that finishes it (:func:`_resume_command`)."""
    if not (out / "manifest.json").exists():  # the manifest is written once the cluster runs
        return "[yellow]interrupted[/] before the campaign started: nothing was written"
    from wingwatch.campaign.store import CampaignStore  # imported once the manifest is: not cut short then
    saved, total = CampaignStore(out).runs_saved()
    return (f"[yellow]interrupted[/]: {saved} of {total} runs saved in {escape(str(out))}; resume with --resume: "
            f"{escape(_resume_command(ctx))}")


def _resume_command(ctx: typer.Context) -> str:
    """The command that finishes the campaign ``campaign run`` of ``ctx`` runs: the one given, its options
    repeated (``--workers``, ``--batch-size``, ``--scheduler``, ...: :func:`wingwatch.cli.command_line`), with
    ``--resume``."""
    from wingwatch.cli import command_line

    line = command_line(ctx)
    return line if ctx.params["resume"] else f"{line} --resume"


def _started(report) -> str:
    return "" if report.start_method is None else f" ({report.start_method})"


def _print_failures(out: Path, limit: int = 5) -> None:
    from collections import Counter

    import numpy as np

    from wingwatch.campaign import load_campaign_results
    from wingwatch.campaign.store import STATUS_FAILED
    from wingwatch.cli import console

    results = load_campaign_results(out)
    failed = results["status"].values == STATUS_FAILED  # (point, run)
    labels = np.broadcast_to(results["point_label"].values.astype(str)[:, None], failed.shape)
    kinds = Counter(zip(labels[failed], results["error_type"].values[failed], results["error_message"].values[failed]))
    for (label, kind, message), count in kinds.most_common(limit):
        console.print(f"[red]{count} run(s) failed[/] at sweep point {escape(label)} with "
                      f"{escape(f'{kind}: {message}')}", highlight=False)
    rest = sum(count for _, count in kinds.most_common()[limit:])
    if rest:
        console.print(f"[red]and {rest} more failed run(s)[/], with other messages: see error_type and "
                      "error_message in the results (load_campaign_results)", highlight=False)


@campaign_app.command("check")
def check_command(file: CampaignArgument) -> None:
    """Validate a campaign file, build every sweep point's simulation and list the points, without running runs."""
    from wingwatch.campaign import load_campaign, plan_campaign
    from wingwatch.campaign.plan import check_points
    from wingwatch.cli import _user_errors, report

    with _user_errors():
        plan = plan_campaign(load_campaign(file))
        check_points(plan)
    report.print(f"[green]ok[/]: {escape(plan.campaign.config.name)}: {len(plan.points)} sweep point(s) x "
                 f"{plan.run_indices.size} runs = {plan.n_runs} runs")
    fixed = [p for p in plan.campaign.config.sweep if not p.is_random and len(p.values) == 1]
    if fixed:
        report.print("  every point: " + ", ".join(f"{p.path} = {p.values[0]!r}" for p in fixed), highlight=False,
                     markup=False)
    for point in plan.points:
        report.print(f"  {point.index}: {point.label} (seed {point.scenario.seed})", highlight=False, markup=False)


@campaign_app.command("summarize")
def summarize_command(
    ctx: typer.Context,
    directory: Annotated[Path, typer.Argument(help="a campaign's results directory")],
    figures: Annotated[bool, typer.Option("--figures/--no-figures", help="write PNG and PDF figures")] = True,
    confidence: Annotated[float, typer.Option(help="confidence level of the interval of the mean")] = 0.95,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="where to write the summary files "
                                                "(default: DIRECTORY/summary)")] = None,
    figure_size: FigureSizeOption = "page",
    dpi: DpiOption = 300.0,
    titles: TitlesOption = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no table and no closing line")] = False,
) -> None:
    """Print per-point statistics over runs and write DIR/summary (summary.nc, summary.csv, figures)."""
    from wingwatch.campaign import load_campaign_results
    from wingwatch.campaign.summary import summarize
    from wingwatch.cli import _remove_earlier_outputs, _say_skipped, _user_errors, command_line, console

    with _user_errors(), figure_options(figures, figure_size, dpi, titles):
        results = load_campaign_results(directory)
        summary = summarize(results, confidence)
        _print_table(results, summary, confidence, quiet)
        out = directory / "summary" if out is None else out
        _remove_earlier_outputs(out, ())  # the figures an earlier summary recorded: none stays out of date
        written, skipped = _write_summary_files(results, summary, out, figures, command_line(ctx))
        if not quiet:
            counts = {k: int(summary[f"runs_{k}"].sum()) for k in ("ok", "failed", "missing")}
            console.print(f"{counts['ok']} runs ok, {counts['failed']} failed, {counts['missing']} not run; "
                          f"wrote {len(written)} files to {out}", markup=False)
        _say_skipped(skipped)  # a notice, not progress: --quiet keeps it


def _print_table(results, summary, confidence: float, quiet: bool) -> None:
    """The statistics per point, agent, fault and metric, as a table on the terminal (not when ``quiet``), and the
    notes on the metrics that diverged in some runs (always, as warnings are)."""
    from rich.console import Console
    from rich.table import Table

    from wingwatch.campaign.summary import (divergence_notes, large_relative_error_notes, render_summary_table,
                                            undefined_notes)
    from wingwatch.cli import console

    table = Table(title=f"{escape(results.attrs['campaign'])}: statistics over runs ({confidence:.0%} CI of the mean)")
    for column in ("point", "agent", "fault", "metric", "n", "mean", "std", "q05", "q50", "q95", "CI"):
        table.add_column(column, justify="left" if column in ("point", "metric") else "right", overflow="fold")
    for row in render_summary_table(summary):
        table.add_row(*map(escape, row))
    if not quiet:
        Console(width=200).print(table)
    for note in undefined_notes(summary) + divergence_notes(summary) + large_relative_error_notes(summary):
        console.print(f"[yellow]note:[/] {escape(note)}", highlight=False)


def _write_summary_files(results, summary, out: Path, figures: bool, history: str) -> tuple[list[Path], list[str]]:
    """summary.nc (made by the command ``history``), summary.csv, the figures (drawn in as many processes as
    ``run``'s, and recorded in ``figures/``:data:`~wingwatch.cli_figures.FIGURE_RECORD` as ``run`` records its
    own, :func:`~wingwatch.cli_figures.write_recorded`) and paper_comparison.md in ``out``; the files written,
    and the names of the figures not written, as no panel of theirs has a value.

    Raises
    ------
    WingwatchError
        ``out`` cannot be written (a read-only results directory, a full
        disk), naming it and the option that writes elsewhere.
    """
    from wingwatch.campaign.summary import summary_datasets, summary_figure_jobs, valueless_figures, write_summary
    from wingwatch.cli import _figure_workers
    from wingwatch.errors import WingwatchError, failure_reason

    try:
        written, skipped = write_summary(summary, out, history), []
        if figures:
            drawn = write_recorded(summary_figure_jobs(results, summary, out / "figures"),
                                   summary_datasets(results, summary), _figure_workers())
            written, skipped = written + drawn, drawn.skipped + valueless_figures(results, summary)
        return written + _paper_rows(summary, out, results, history), skipped
    except (OSError, RuntimeError) as exc:  # netCDF-C raises RuntimeError for an HDF error
        raise WingwatchError(f"cannot write the summary to {out} ({failure_reason(exc)}); the table above is "
                             "complete; write the summary files elsewhere with --out DIR") from None


def _paper_rows(summary, out: Path, results=None, history: str = "wingwatch.cli_campaign._paper_rows") -> list[Path]:
    """paper_comparison.md when the campaign is a paper study (one point with wind, one without); ``results``, the
    campaign's runs, add how many seeds reach the paper's values; ``history``, the command, ends the file (as it
    is summary.nc's, :func:`~wingwatch.provenance.file_attrs`)."""
    from wingwatch.campaign.summary import paper_campaign_rows
    from wingwatch.errors import WingwatchError
    from wingwatch.provenance import file_attrs
    from wingwatch.report import render_comparison
    from wingwatch.results import write_completed_text

    try:
        rows = paper_campaign_rows(summary, results=results)
    except WingwatchError:
        return []
    header = "Our numbers are statistics over the campaign's runs (seeds)."
    return [write_completed_text(out / "paper_comparison.md", render_comparison(rows, header, file_attrs(history)))]
