"""The warning classes of a scenario file's own advice: settings that nothing reads, renamed keys, printed gains
that may not fit, accommodation that cannot act.

Apart from the tables (:mod:`~wingwatch.scenario.tables`) and the
:class:`~wingwatch.scenario.build.Scenario` that raise them, below both, so
that either imports them and a warning filter (or ``from wingwatch import
...``) finds them in one module. The advice of the modules a scenario builds
on (a run too short, an aliased signal, a setting nothing reads) is defined
in those modules (:mod:`wingwatch.timing`, :mod:`wingwatch.errors`, ...);
:mod:`wingwatch.scenario` re-exports both kinds.
"""

from __future__ import annotations

from wingwatch.errors import UnusedSettingWarning, WingwatchWarning
from wingwatch.health import PartialAccommodationWarning

__all__ = ["UnusedTableWarning", "RenamedKeyWarning", "PaperGainsOnOtherModelWarning",
           "PaperGainsWithOtherWeightsWarning", "IneffectiveAccommodationWarning", "UnflownFaultAccommodationWarning"]


class UnusedTableWarning(UnusedSettingWarning):
    """A scenario table is given but nothing reads it (for example [flight] with control.source = 'zero')."""


class RenamedKeyWarning(WingwatchWarning, FutureWarning):
    """A scenario file gives a key by its old name (:data:`~wingwatch.scenario.tables.RENAMED_FAULT_KEYS`); it is
    read for one more release.

    A FutureWarning, not a DeprecationWarning: the key is in the user's
    file, and Python hides DeprecationWarnings outside ``__main__``.
    """


class PaperGainsOnOtherModelWarning(WingwatchWarning):
    """``estimator.gains = "paper"`` on a model of the paper's sizes whose matrices differ from eq. 29.

    The printed gains (eq. 30) were designed for eq. 29's A, B, C, E, F;
    on another model nothing but the numerical stability check of eq. 14
    vouches for them.
    """


class PaperGainsWithOtherWeightsWarning(WingwatchWarning):
    """``estimator.gains = "paper"`` with rho1, rho2 or mu other than those the printed gains were designed with.

    Eq. 30's gains go with rho1 = rho2 = 0.5 and mu = 1.2 (Table 2); with
    other weights the error system of eq. 14 changes (mu enters A1 through
    S = mu F^T), and nothing but its numerical stability check vouches for
    the gains.
    """


class IneffectiveAccommodationWarning(PartialAccommodationWarning):
    """Accommodation acts through actuators that ignore the command (lock_in_place, hard_over, floating).

    Their output after the onset does not depend on the command, so the
    correction B^+ F f_hat cannot act through them: it only winds their
    command up (to the flight layer's saturation).
    """


class UnflownFaultAccommodationWarning(PartialAccommodationWarning):
    """Under a flight source, UAVs with additive faults are not accommodated: the flown aircraft never feels them.

    See :meth:`~wingwatch.scenario.build.Scenario._compensable_agents`.
    """
