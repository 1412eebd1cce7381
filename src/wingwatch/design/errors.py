"""Design errors that say why a design was refused."""

from __future__ import annotations

from wingwatch.errors import DesignError, WingwatchWarning

__all__ = ["InfeasibleDesignError", "UnverifiedDesignError", "UndetectableModelError", "UnobservableModelError",
           "PinnedDesignWarning", "MuScaleWarning"]


class InfeasibleDesignError(DesignError):
    """The LMIs have no solution for the requested options (reason ``"infeasible"``)."""

    reason = "infeasible"


class UnverifiedDesignError(DesignError):
    """The solver returned gains that fail the independent verification (reason ``"unverified"``).

    Attributes
    ----------
    verification : Verification or None
        The failed verification, for inspection.
    """

    reason = "unverified"

    def __init__(self, message: str, verification=None) -> None:
        super().__init__(message)
        self.verification = verification


class UndetectableModelError(DesignError):
    """(A1, C1) is not detectable: no gains can make the error converge (reason ``"undetectable"``)."""

    reason = "undetectable"


class UnobservableModelError(DesignError):
    """(A1, C1) is not observable: some pole of the error dynamics cannot be placed (reason ``"unobservable"``).

    The pair may still be detectable (every hidden mode stable), and the LMI design then still applies.
    """

    reason = "unobservable"


class PinnedDesignWarning(WingwatchWarning):
    """Gains loaded from a design file that certifies the leader-pinned L + G, which the simulator does not run
    (:data:`~wingwatch.topology.PINNED_NOT_SIMULATED`): a scenario refuses them."""


class MuScaleWarning(WingwatchWarning):
    """A design at the default mu (the paper's 1.2) whose gains the gain bound holds back, on a model whose
    mu ||F||^2 is far above the paper model's: a smaller mu would give a smaller gamma with the same bound
    (docs/design.md section 4)."""
