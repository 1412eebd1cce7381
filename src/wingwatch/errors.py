"""Exceptions and the base of the warnings raised by wingwatch.

Every error a user can trigger with bad input derives from
:class:`WingwatchError`, so a caller (or the command line) can catch one type
and print its message, which always names the offending quantity: a
:class:`ConfigurationError` what a simulation is given from Python, a
:class:`ScenarioError` a scenario or campaign file (of which the first is
a kind, for code written when the API raised ScenarioError), and
:class:`ModelError`, :class:`TopologyError`, :class:`DesignError` and
:class:`SimulationError` the model, the graph, the design and the run. Every
warning class wingwatch defines derives from :class:`WingwatchWarning`, so
that one filter reaches them all, e.g. ``warnings.simplefilter("error",
WingwatchWarning)``. Each warning is attributed to the first line outside
the package that led to it, the user's own (:func:`caller_stacklevel`).
"""

from __future__ import annotations

import dataclasses
import os
import sys

_PACKAGE_DIRECTORY = os.path.dirname(os.path.abspath(__file__)) + os.sep


class WingwatchError(ValueError):
    """Base class for all input and design errors raised by wingwatch."""


class ModelError(WingwatchError):
    """A linear agent model is malformed (shapes, non-finite entries, rank)."""


class TopologyError(WingwatchError):
    """A communication graph is malformed, disconnected or not reachable."""


class DesignError(WingwatchError):
    """An estimator design is infeasible, unverified or degenerate."""


class ScenarioError(WingwatchError):
    """A scenario or campaign file is malformed or inconsistent."""


class ConfigurationError(ScenarioError):
    """What a simulation is given from Python is malformed or inconsistent: a :class:`~wingwatch.simulate.Simulation`'s
    arguments (the time grid, the seed, the initial state), a :class:`~wingwatch.signals.FaultSchedule` or a fault
    signal, the disturbances, actuator or communication failures.

    No file is involved: the message names the argument (``FaultSchedule
    faults[1][0]: ...``). A :class:`ScenarioError` too, the class these were
    raised as before, so that code catching that catches them; a scenario
    file's own errors stay ScenarioErrors, naming the file's key
    (``faults[1].channel: ...``), also when this class is their cause.
    """


class InputFileMissingError(ScenarioError):
    """A scenario or campaign file that does not exist, whose name is no built-in one either."""


class SimulationError(WingwatchError):
    """A simulation produced non-finite values or was asked something impossible, or results were given to what
    cannot use them (a metric of results that lack a variable it needs, of a batch where it takes one run).

    ``partial``: when raised while a run was being simulated, what had been
    simulated before it (:class:`~wingwatch.simulate.PartialResults`: the
    records of the blocks completed and the events), else None.
    """

    partial = None


class SimulationInterrupted(KeyboardInterrupt):
    """A simulation stopped by the user (Ctrl-C, SIGINT) at the end of a block.

    ``partial`` (:class:`~wingwatch.simulate.PartialResults`) holds what had
    been simulated: the records, events and supervisor outputs up to
    ``partial.until`` s. A KeyboardInterrupt, so that code that stops on one
    stops on it too; a second Ctrl-C stops at once, without partial results.
    """

    def __init__(self, partial) -> None:
        self.partial = partial
        super().__init__(f"interrupted at t = {seconds(partial.until)}")


class MissingVariableError(SimulationError, ScenarioError):
    """Results lack a variable that what they were given to needs (a metric, a figure): the run did not record it
    (``Simulation.run(variables=...)``, a scenario's ``[simulation] record``).

    A :class:`SimulationError`, as results given to what cannot use them are;
    a :class:`ScenarioError` too, which the figures raised for it before, so
    that code catching either catches it. ``variables``: those lacking, and
    ``needed_by``: what needs them (``plot_states``, ``fault_estimation_metrics``).
    """

    def __init__(self, variables, needed_by: str) -> None:
        self.variables, self.needed_by = tuple(variables), needed_by
        super().__init__(f"{needed_by} needs variable(s) {', '.join(self.variables)}, which the results lack "
                         "(not recorded: Simulation.run(variables=...), [simulation] record)")


def require_variables(ds, names, needed_by: str) -> None:
    """Raise :class:`MissingVariableError` naming those of the variables ``names`` that the results ``ds`` (an
    xarray Dataset) lack, each once, and ``needed_by``, what needs them.

    Examples
    --------
    >>> try:
    ...     require_variables({"f": 0.0}, ("f", "f_hat"), "plot_faults")
    ... except MissingVariableError as exc:
    ...     exc.variables, str(exc).split(" (")[0]
    (('f_hat',), 'plot_faults needs variable(s) f_hat, which the results lack')
    """
    if missing := list(dict.fromkeys(name for name in names if name not in ds)):
        raise MissingVariableError(missing, needed_by)


class BatchCouplingError(SimulationError):
    """The runs of a batch would affect one another (a redesign for some of them): simulate them one at a time.

    ``cause`` says what would couple them; the message adds what to do from Python.
    """

    def __init__(self, cause: str) -> None:
        self.cause = cause
        super().__init__(f"{cause}: simulate these runs one at a time (Simulation.run([r]) for each r, or a "
                         "campaign, whose batches fall back to single runs)")


class RecordMemoryError(SimulationError):
    """A run would hold more memory at its peak than is available, or a record array it needs was refused by the
    system: refused before the run simulates.

    ``size`` says how much it needs (:meth:`wingwatch.memory.MemoryEstimate.describe`,
    or the array refused) and how much is available under which limit
    (:func:`wingwatch.memory.memory_limit`); the message adds what to do from Python (the
    command line says what to change in the scenario file instead), ``record_agents``
    among it where ``leader_peak`` (what recording only the leader needs, "12 MB at its peak,
    3.4 GB less") is given.
    """

    def __init__(self, size: str, leader_peak: str | None = None) -> None:
        self.size = size
        agents = "" if leader_peak is None else (
            f"record fewer UAVs (Simulation(record_agents=[...]): a scenario's [simulation] record_agents; with only "
            f"the leader recorded the run needs {leader_peak}), ")
        super().__init__(f"{size}: raise record_dt, record fewer variables (Simulation.run(variables=...), or "
                         f"Simulation(record=...): a scenario's [simulation] record), {agents}or simulate fewer runs "
                         "at a time")


class ResultsWriteError(WingwatchError):
    """A campaign's batch file could not be written (a full disk, an HDF error); ``path`` names it."""

    def __init__(self, message: str, path) -> None:
        self.path = path
        super().__init__(message)


class ClusterError(WingwatchError):
    """A campaign's Dask cluster cannot run it: its workers did not start, or one cannot run wingwatch's batches."""


def seconds(start: float, end: float | None = None) -> str:
    """A time (``start s``) or a range of times (``start..end s``) for a message, to 10 significant digits.

    Neither float noise nor lost precision: a record time such as
    3999 * 0.1 = 399.90000000000003 reads 399.9, and a long run's
    39999999.9 stays itself, where ``%g`` would print 4e+07.

    Examples
    --------
    >>> seconds(0.0, 3999 * 0.1)
    '0..399.9 s'
    >>> seconds(0.1 + 0.2)
    '0.3 s'
    """
    return f"{start:.10g} s" if end is None else f"{start:.10g}..{end:.10g} s"


def failure_reason(exc: BaseException, with_file: bool = True) -> str:
    """Why a file could not be written or read, for a message: the system's reason, else the error's type and text.

    An OSError says ``strerror`` (after the file it names, if ``with_file``),
    not its ``[Errno 28]`` prefix nor a ``None`` for a missing file name;
    anything else (netCDF-C's RuntimeError for an HDF error) ``Type: text``.

    Examples
    --------
    >>> failure_reason(OSError(28, "No space left on device", "out.nc")), failure_reason(OSError(28, "Full"))
    ('out.nc: No space left on device', 'Full')
    >>> failure_reason(OSError(28, "Full", "out.nc"), with_file=False), failure_reason(RuntimeError("HDF error"))
    ('Full', 'RuntimeError: HDF error')
    """
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.filename}: {exc.strerror}" if with_file and exc.filename else exc.strerror
    return f"{type(exc).__name__}: {exc}"


class WingwatchWarning(UserWarning):
    """Base class of the warnings wingwatch defines (a scenario's advice, a degenerate or unstable estimator, ...)."""


class UnusedSettingWarning(WingwatchWarning):
    """A setting is given but nothing reads it: a scenario file's (for example health.window with the peak
    threshold) or a Simulation's argument built in Python (a radio failure in ``communication`` that starts once its
    UAV has left the formation).

    Defined here, where both the scenario's build and the simulation's checks reach it; imported by
    :mod:`wingwatch.scenario`, where it was defined before (``from wingwatch.scenario import UnusedSettingWarning``
    still works).
    """


def caller_stacklevel() -> int:
    """The ``stacklevel`` of ``warnings.warn`` that names the first caller outside wingwatch.

    Called as ``warnings.warn(message, category, stacklevel=caller_stacklevel())``
    from any depth in the package: the warning then shows the user's line
    (their script's ``scenario.build()``, say) rather than the library's, and
    a filter by ``module`` matches the user's module, whatever path inside
    wingwatch led to the warning (pandas' ``find_stack_level`` does the same).
    With no frame outside the package, the outermost frame is named.

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     warnings.warn("advice", WingwatchWarning, stacklevel=caller_stacklevel())
    >>> caught[0].filename == __file__ or caught[0].filename.startswith("<doctest")
    True
    """
    frame, level = sys._getframe(1), 1  # the function that warns: stacklevel 1
    while frame.f_back is not None and _in_package(frame):
        frame, level = frame.f_back, level + 1
    return level


def _in_package(frame) -> bool:
    """Whether ``frame`` runs the package's code: a function of its files, or the ``__init__`` that
    ``dataclasses`` generates for one of its classes (compiled from ``"<string>"`` in the class's module), which
    calls ``__post_init__`` (a ``Simulation``'s build-time warnings); or ``dataclasses.replace`` itself, which
    calls that ``__init__`` (a copy of a Simulation, ``dataclasses.replace(sim, estimator=...)``, warns at the
    user's line, not at the standard library's)."""
    filename = frame.f_code.co_filename
    return filename.startswith(_PACKAGE_DIRECTORY) or filename == dataclasses.__file__ or (
        filename == "<string>" and str(frame.f_globals.get("__name__", "")).startswith("wingwatch."))
