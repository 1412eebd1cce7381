"""Exceptions and the base of the warnings raised by wingwatch.

Every error a user can trigger with bad input derives from
:class:`WingwatchError`, so a caller (or the command line) can catch one type
and print its message, which always names the offending quantity. Every
warning class wingwatch defines derives from :class:`WingwatchWarning`, so
that one filter reaches them all, e.g. ``warnings.simplefilter("error",
WingwatchWarning)``.
"""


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


class SimulationError(WingwatchError):
    """A simulation produced non-finite values or was asked something impossible."""


class BatchCouplingError(SimulationError):
    """The runs of a batch would affect one another (a redesign for some of them): simulate them one at a time.

    ``cause`` says what would couple them; the message adds what to do from Python.
    """

    def __init__(self, cause: str) -> None:
        self.cause = cause
        super().__init__(f"{cause}: simulate these runs one at a time (Simulation.run([r]) for each r, or a "
                         "campaign, whose batches fall back to single runs)")


class ClusterError(WingwatchError):
    """A campaign's Dask cluster cannot run it: its workers did not start, or one cannot run wingwatch's batches."""


class WingwatchWarning(UserWarning):
    """Base class of the warnings wingwatch defines (a scenario's advice, a degenerate or unstable estimator, ...)."""
