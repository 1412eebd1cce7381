"""``wingwatch design``: synthesise and verify estimator gains from the command line.

The lead's :mod:`wingwatch.cli` calls :func:`register` to add the command to
its typer app. This module only parses, calls :mod:`wingwatch.design` and
prints.
"""

from __future__ import annotations

import contextlib
import math
import re
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from wingwatch.errors import WingwatchError
from wingwatch.formatting import and_listed, setting_value

__all__ = ["design_command", "register", "PRESETS"]

PRESETS = ("paper",)


def _problem(preset: str | None, scenario: Path | None):
    """(model, topology, reference designs to compare with, the scenario's design options by key)."""
    if (preset is None) == (scenario is None):
        raise WingwatchError("give exactly one of --preset NAME or --scenario FILE")
    if preset is not None:
        if preset != "paper":
            raise WingwatchError(f"unknown preset {preset!r}; available: {', '.join(PRESETS)}")
        from wingwatch.presets import paper_estimator, paper_model
        from wingwatch.topology import Topology

        return paper_model(), Topology.paper_both_way(), {"paper (eq. 30)": paper_estimator()}, {}
    try:
        from wingwatch.scenario import load_scenario  # the scenario module (imported lazily)
    except ImportError as exc:
        raise WingwatchError(f"scenario files need wingwatch.scenario, which is not available: {exc}") from None
    loaded = load_scenario(scenario)
    model, topology = loaded.build_model(), loaded.build_topology()
    references = {}
    kind = getattr(getattr(loaded, "estimator", None), "gains", "design")
    skipped = None
    if kind == "file" and not (path := loaded.design_file_path()).exists():
        # designing the file the scenario refers to: there is nothing to compare with yet
        skipped = f"estimator.file {path} does not exist (yet)"
    elif kind == "paper" and (misfit := loaded.paper_gains_misfit(model)):
        skipped = misfit
    if skipped:
        from wingwatch.cli import console

        console.print(f"note: the scenario's own gains are not compared: {skipped}", markup=False, highlight=False)
    elif kind != "design":
        from wingwatch.estimator import IntermediateEstimator

        gains, _ = loaded.build_gains(model, topology)
        references[f"scenario ({loaded.estimator.gains})"] = IntermediateEstimator(model, gains)
    est = getattr(loaded, "estimator", None)
    given = {f"estimator.{name}": (name, getattr(est, name)) for name in ("rho1", "rho2", "mu")
             if getattr(est, name, None) is not None}
    design = getattr(est, "design", None) or {}
    given.update({f"estimator.design.{name}": (name, value) for name, value in design.items()})
    return model, topology, references, given


def _comparison_table(comparison) -> Table:
    table = Table(title=f"designs compared on {escape(comparison.where)}")
    table.add_column("quantity")
    for s in comparison.summaries:
        table.add_column(escape(s.name), justify="right", overflow="fold")
    for label, cells in comparison.rows():  # the rows of compare_designs' own report: one list of quantities
        table.add_row(escape(label), *cells)
    return table


def design_command(
    ctx: typer.Context,
    preset: Annotated[Optional[str], typer.Option(
        help="Built-in problem: 'paper' (eq. 29 model, eq. 28 graph).")] = None,
    scenario: Annotated[Optional[Path], typer.Option(help="Scenario file giving the model and the graph.")] = None,
    json_out: Annotated[Optional[Path], typer.Option(
        "--json", help="Write the design (gains, gamma, region, poles, verification) to this JSON file.")] = None,
    solver: Annotated[str, typer.Option(help="SDP solver: CLARABEL or SCS.")] = "CLARABEL",
    objective: Annotated[str, typer.Option(help="min_gamma, or min_gain (needs --gamma).")] = "min_gamma",
    gamma: Annotated[Optional[float], typer.Option(help="Fixed H-infinity bound for --objective min_gain.")] = None,
    decay_rate: Annotated[float, typer.Option(help="Poles left of -alpha (1/s).")] = 1.0,
    disk_radius: Annotated[float, typer.Option(
        help="Poles within this radius (rad/s) of -disk_center; 0 disables.")] = 100.0,
    disk_center: Annotated[float, typer.Option(help="Centre -c of the pole disk (rad/s).")] = 0.0,
    gain_bound: Annotated[float, typer.Option(
        help="Bound on the LMI surrogate ||Y|| / lambda_min(P) of |[K1;K3]| and |[K2;K4]|, which it caps "
             "conservatively (with min_gain: the cap of its search); 0 disables.")] = 200.0,
    rho1: Annotated[float, typer.Option(help="Weight of the centralized output error.")] = 0.5,
    rho2: Annotated[float, typer.Option(help="Weight of the distributed output error.")] = 0.5,
    mu: Annotated[Optional[float], typer.Option(
        help="S = mu F^T (eq. 13). Left out: the scenario's estimator.mu (or estimator.design.mu), else 1.2 "
             "(Table 2) with a warning (MuScaleWarning) if the gain bound holds the design back on a model with a "
             "large F; a --mu given, even 1.2, is used without the warning.")] = None,
    poles: Annotated[Optional[str], typer.Option(
        help="Place the poles of one UAV's error dynamics A1 - rho1 [K1; K3] C1 instead of the LMI design: "
             "n + q poles (1/s), comma-separated, complex ones as -8+6j with their conjugates, e.g. "
             "--poles=-10,-12,-15,-8+6j,-8-6j (the decentralised estimator, rho2 = 0).")] = None,
    pinned: Annotated[bool, typer.Option(help="Design for the leader-pinned L + G.")] = False,
    margin: Annotated[float, typer.Option(help="Enlarge the certified spectrum region by this much.")] = 0.0,
    compare: Annotated[bool, typer.Option(help="Compare with the preset's printed gains.")] = True,
) -> None:
    """Synthesise distributed-estimator gains with an LMI certificate, verify them, and report."""
    from wingwatch.cli import ReportConsole, _check_writable, _user_errors, _warn, command_line
    from wingwatch.cli import console as messages
    from wingwatch.design import (DesignOptions, SpectrumRegion, compare_designs, synthesize_gains,
                                  write_design_file)

    console = ReportConsole()  # a closed stdout (| head) silences it rather than ending the command
    with _user_errors(), _options_as_flags():
        model, topology, references, given = _problem(preset, scenario)
        if json_out is not None:
            _check_writable(json_out)
        mu = _scenario_mu(mu, given)
        if poles is not None:
            _check_placement_flags(ctx, rho2)
            options = DesignOptions(rho1=rho1, rho2=0.0, mu=mu)
        else:
            options = DesignOptions(rho1=rho1, rho2=rho2, mu=mu, decay_rate=decay_rate,
                                    disk_center=disk_center, disk_radius=disk_radius or None,
                                    gain_bound=gain_bound or None, objective=objective, gamma=gamma,
                                    solver=solver, pinned=pinned)
        if options.rho2 > 0 and not math.isclose(options.rho1 + options.rho2, 1.0, rel_tol=1e-9):
            _warn(_weights_note(options.rho1, options.rho2, _given_weights(ctx)))
        if ignored := _unused_scenario_options(given, options):  # said rather than dropped silently
            _warn(ignored)
        if poles is not None:
            _place_poles(ctx, model, topology, references, poles, options, json_out, compare, console)
            return
        target = SpectrumRegion.from_topology(topology, pinned=pinned, margin=margin) if margin else topology
        result = synthesize_gains(model, target, options)
        if json_out is not None:  # first: the work is kept whatever happens to stdout
            write_design_file(result, json_out, command_line(ctx))
            messages.print(f"design written to {json_out}", markup=False, highlight=False)
        console.print(result.report(), markup=False, highlight=False, soft_wrap=True)
        for name in ("K1", "K2", "K3", "K4"):
            console.print(f"{name} =\n{getattr(result.gains, name).round(4)}", markup=False, highlight=False)
        if compare and topology.n_agents <= 64:
            designs = {**references, "wingwatch (LMI)": result} if references else {"wingwatch (LMI)": result}
            console.print(_comparison_table(compare_designs(designs, topology, pinned)))


def _unused_scenario_options(given: dict, options) -> str | None:
    """What is said of the scenario's design settings ``given`` (key -> (option, value), :func:`_problem`) that
    differ from the design's ``options``: each with the scenario's value and the design's, and that they are not
    used, as the command line is the only source of options but mu; None when none differ.

    Examples
    --------
    >>> from wingwatch.design import DesignOptions
    >>> _unused_scenario_options({"estimator.rho2": ("rho2", 0.0)}, DesignOptions(rho2=0.5)).split(": `")[0]
    "the scenario's estimator.rho2 = 0 is not used (this design has rho2 = 0.5)"
    >>> given = {"estimator.rho1": ("rho1", 0.3), "estimator.mu": ("mu", 1.2),
    ...          "estimator.design.solver": ("solver", "SCS")}
    >>> _unused_scenario_options(given, DesignOptions(rho1=0.5, mu=1.2)).split(": `")[0]
    "the scenario's estimator.rho1 = 0.3 and estimator.design.solver = 'SCS' are not used (this design has rho1 = 0.5, \
solver = 'CLARABEL')"
    """
    differ = [(key, name, value) for key, (name, value) in given.items() if getattr(options, name, None) != value]
    if not differ:
        return None
    settings = and_listed([f"{key} = {setting_value(value)}" for key, _, value in differ])
    designs = ", ".join(f"{name} = {setting_value(getattr(options, name, None))}" for _, name, _ in differ)
    verb = "is" if len(differ) == 1 else "are"
    return (f"the scenario's {settings} {verb} not used (this design has {designs}): `wingwatch design` takes its "
            "options from the command line only, but for mu, which it takes from the scenario unless --mu is given "
            "(see --help)")


def _scenario_mu(mu: float | None, given: dict) -> float | None:
    """``--mu`` if given, else the scenario's mu (``estimator.mu`` or ``estimator.design.mu``), said in a note:
    mu is the coordinates its gains and fault estimates live in (S = mu F^T), so a design for the scenario
    keeps it unless told otherwise. None (the design's 1.2) when neither gives one."""
    if mu is not None:
        return mu
    from wingwatch.cli import console

    for key, (name, value) in given.items():
        if name == "mu":
            console.print(f"note: mu = {value:g} from the scenario's {key} (--mu to design for another)",
                          markup=False, highlight=False)
            return float(value)
    return None


#: The options of the LMI design, which pole placement does not use (it optimises nothing: the poles are the design).
_LMI_OPTIONS = ("solver", "objective", "gamma", "decay_rate", "disk_radius", "disk_center", "gain_bound", "pinned",
                "margin")


def _check_placement_flags(ctx: typer.Context, rho2: float) -> None:
    """Refuse, with ``--poles``, a nonzero ``--rho2`` and the LMI design's options given on the command line."""
    from wingwatch.errors import DesignError

    if "rho2" in _given_weights(ctx) and rho2 != 0:
        raise DesignError(f"--rho2 {rho2:g} with --poles: pole placement gives the decentralised estimator "
                          "(rho2 = 0), as the distributed one's graph modes depend on the Laplacian's eigenvalues "
                          "and are not placed; leave --rho2 out or set it to 0")
    given = [name for name in _LMI_OPTIONS if _given(ctx, name)]
    if given:
        flags = ", ".join(f"--{name.replace('_', '-')}" for name in given)
        raise DesignError(f"{flags} {'is an option' if len(given) == 1 else 'are options'} of the LMI design, not "
                          "used with --poles (pole placement optimises nothing: the poles are the design); leave "
                          f"{'it' if len(given) == 1 else 'them'} out, or drop --poles for the LMI design")


def _place_poles(ctx: typer.Context, model, topology, references: dict, poles: str, options, json_out,
                 compare: bool, console) -> None:
    """``--poles``: gains from :func:`~wingwatch.design.place_estimator_poles`, verified on the graph, reported,
    written (``--json``, a design file without a certificate) and compared with the reference designs."""
    from wingwatch.cli import command_line
    from wingwatch.cli import console as messages
    from wingwatch.design import compare_designs, place_estimator_poles, verify_gains, write_placement_file
    from wingwatch.errors import DesignError
    from wingwatch.estimator import IntermediateEstimator
    from wingwatch.formatting import complex_number
    from wingwatch.values import read_poles

    try:
        wanted = read_poles(poles)
    except ValueError as exc:
        raise DesignError(str(exc)) from None
    gains = place_estimator_poles(model, wanted, rho1=options.rho1, mu=options.mu)
    estimator = IntermediateEstimator(model, gains)
    verification = verify_gains(estimator, topology)
    if json_out is not None:  # first: the work is kept whatever happens to stdout
        write_placement_file(gains, wanted, json_out, command_line(ctx), verification)
        messages.print(f"design written to {json_out}", markup=False, highlight=False)
    placed = ", ".join(complex_number(z, real_alone=True) for z in wanted)
    console.print(f"pole placement: A1 - rho1 [K1; K3] C1 (eq. 16) has the poles {placed} ({gains.weights_text()}): "
                  "the decentralised estimator, K2 = K4 = 0, whose every graph mode is that matrix",
                  markup=False, highlight=False, soft_wrap=True)
    console.print(verification.report(), markup=False, highlight=False, soft_wrap=True)
    for name in ("K1", "K2", "K3", "K4"):
        console.print(f"{name} =\n{getattr(gains, name).round(4)}", markup=False, highlight=False)
    if compare and topology.n_agents <= 64:
        console.print(_comparison_table(compare_designs({**references, "placed (poles)": estimator}, topology)))


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether option ``name`` was given on the command line or in the environment, not left at its default.

    The sources are compared by name: typer's context may hold its own copy
    of click's ``ParameterSource``, whose members are not click's.
    """
    return getattr(ctx.get_parameter_source(name), "name", None) in ("COMMANDLINE", "ENVIRONMENT", "PROMPT")


def _given_weights(ctx: typer.Context) -> tuple[str, ...]:
    """The weights (``rho1``, ``rho2``) the user gave, on the command line or in the environment (:func:`_given`)."""
    return tuple(name for name in ("rho1", "rho2") if _given(ctx, name))


def _weights_note(rho1: float, rho2: float, given: tuple[str, ...] = ("rho1",)) -> str:
    """What to say of weights that do not sum to 1, as the paper takes them (after eq. 9).

    They are valid (they scale the two gains, which is why ``EstimatorGains``
    and ``DesignOptions`` take any positive ones), but ``--rho1 0.3`` alone
    likely meant ``--rho2 0.7``, and ``--rho2 0.3`` alone ``--rho1 0.7``: the
    advice changes the weight the user did not give, never their own.

    Parameters
    ----------
    rho1, rho2 : float
        The weights of the design.
    given : tuple of str
        Which of ``"rho1"`` and ``"rho2"`` the user gave (:func:`_given_weights`): the other weight is the one
        advised; with both, either (rho2 first); with neither, rho2.
    """
    other = {"rho2": rho1, "rho1": rho2}  # the weight to change: 1 minus the other one
    changed = ("rho1",) if given == ("rho2",) else ("rho2", "rho1") if len(given) == 2 else ("rho2",)
    offers = [f"--{name} {1 - other[name]:.6g}" for name in changed if other[name] < 1]
    advice = f", but for the paper's convention give {' or '.join(offers)}" if offers else ""
    return (f"rho1 + rho2 = {rho1 + rho2:.6g} (--rho1 {rho1:g}, --rho2 {rho2:g}), where the paper takes weights "
            "that sum to 1 (eq. 9): the design is valid for any positive weights, which scale the two gains "
            f"(docs/design.md){advice}")


#: The design options a message may name by their Python names (DesignOptions' fields) that are this command's
#: options too; single words (mu, gamma) read as the quantities they are.
_OPTION_FLAGS = ("disk_radius", "disk_center", "decay_rate", "gain_bound")


@contextlib.contextmanager
def _options_as_flags():
    """Re-raise a DesignError whose message names a design option (``enlarge disk_radius``) with the command's
    flag beside it (``disk_radius (--disk-radius)``): the messages are the Python API's."""
    from wingwatch.errors import DesignError

    try:
        yield
    except DesignError as exc:
        pattern = r"(?<![\w-])(" + "|".join(_OPTION_FLAGS) + r")(?![\w(])"
        text = re.sub(pattern, lambda m: f"{m.group(1)} (--{m.group(1).replace('_', '-')})", str(exc))
        if text == str(exc):
            raise
        raise DesignError(text) from None


def register(app: typer.Typer) -> None:
    """Add ``design`` to the wingwatch typer app."""
    app.command("design")(design_command)
