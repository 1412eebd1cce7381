"""Tests of the values users give: a finite real number, an index, a set of labels, finite arrays.

Shared by the modules that check their inputs (signals, actuators,
communication failures, supervisors, the health monitor, the model's and
the graph's labels), so that each refuses a bool, a NaN, a float index or a
repeated label the same way.
"""

from __future__ import annotations

import numbers
from collections import Counter
from typing import Sequence

import numpy as np

from wingwatch.errors import ScenarioError

__all__ = ["is_number", "checked_number", "is_index", "checked_labels", "first_non_finite", "checked_event_times",
           "MAX_MAGNITUDE", "magnitude_problem", "read_pole", "read_poles"]

#: Largest magnitude of an estimator gain's entry, of a weight (rho1, rho2, mu) and of a link's weight. The
#: estimator's matrices are products of them with the model and of the graph's eigenvalues (A1 of eq. 16 holds
#: mu^2 F^T A F, a mode of eq. 14 rho2 lambda Kbar2 C1): from about 1e154 on these overflow to inf or NaN, which
#: the eigenvalue solvers refuse ("Array must not contain infs or NaNs"), and far below that every other term is lost
#: to rounding. 1e12 is the bound a design file's gains have always had (``wingwatch.design.files.MAX_GAIN``).
MAX_MAGNITUDE = 1e12


def is_number(value) -> bool:
    """True for a finite real number (not a bool).

    >>> is_number(2), is_number(float("nan")), is_number(True), is_number("3")
    (True, False, False, False)
    """
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and bool(np.isfinite(value))


_SIGNS = {"positive": ("positive ", lambda x: x > 0), "non-negative": ("non-negative ", lambda x: x >= 0),
          "any": ("", lambda x: True)}


def checked_number(value, name: str, *, sign: str = "positive", unit: str = "",
                   error: type[Exception] = ScenarioError) -> float:
    """``value`` as a float when it is a finite real number of the given ``sign`` ("positive", "non-negative" or
    "any"; a 0-d array counts as its entry), or ``error`` saying what ``name`` (with its ``unit``) must be.

    The one check behind a step, a tolerance, a weight or a margin given to a function, so that each refuses a
    bool, a NaN or text with the same words.

    >>> checked_number(0.01, "dt", unit=" (s)")
    0.01
    >>> checked_number(0.0, "dt", unit=" (s)")
    Traceback (most recent call last):
    ...
    wingwatch.errors.ScenarioError: dt must be a positive finite number (s), got 0.0
    """
    adjective, holds = _SIGNS[sign]
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if not is_number(value) or not holds(value):
        raise error(f"{name} must be a {adjective}finite number{unit}, got {value!r}")
    return float(value)


def is_index(value, size: float = np.inf) -> bool:
    """True for an integer in 0..size-1 (not a bool).

    >>> is_index(2, 4), is_index(4, 4), is_index(True), is_index(1.0)
    (True, False, False, False)
    """
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and 0 <= value < size


def read_pole(value) -> complex:
    """A pole (1/s) as a user gives it: a number, or a complex one as text (``"-3+4j"``, ``"-3 - 4j"``).

    A scenario's TOML has no complex numbers, and a command line gives text; Python's own spelling of one
    (``j``) is read, spaces allowed. Raises ValueError naming the value otherwise (a scenario adds the key).

    >>> read_pole(-5.0), read_pole("-3 - 4j")
    ((-5+0j), (-3-4j))
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return complex(value)
    try:
        if isinstance(value, str):
            return complex(value.replace(" ", ""))
    except ValueError:
        pass
    raise ValueError(f"{value!r} is not a pole: give a number, or a complex pole as text such as '-3+4j'")


def read_poles(text: str, where: str = "--poles") -> list[complex]:
    """The poles of a comma-separated list (``"-10, -12, -8+6j, -8-6j"``), each read by :func:`read_pole`.

    ``where`` names the list in the ValueError of an entry that is no pole (``--poles[2]: 'x' is not a pole:
    ...``), counted from 0 as a scenario's ``estimator.poles[2]`` is.
    """
    poles = []
    for k, entry in enumerate(text.split(",")):
        try:
            poles.append(read_pole(entry.strip()))
        except ValueError as exc:
            raise ValueError(f"{where}[{k}]: {exc}") from None
    return poles


def magnitude_problem(values) -> str | None:
    """What is wrong with ``values`` (a number or an array of finite numbers) when an entry's magnitude exceeds
    :data:`MAX_MAGNITUDE`, for a message that names the setting first; None when none does.

    >>> magnitude_problem(1e308)
    '1e+308 is above 1e+12, the largest gain, weight or link weight: the estimator matrices built from it (A1 of \
eq. 16, the error system of eq. 14) overflow or lose every other term to rounding'
    >>> magnitude_problem([[1.0, -2e13]])[:48], magnitude_problem([0.5, 1.2])
    ('has an entry of -2e+13, above 1e+12, the largest', None)
    """
    array = np.asarray(values, dtype=float)
    if not array.size or not np.any(np.abs(array) > MAX_MAGNITUDE):  # NaN is no magnitude: finiteness is checked
        return None                                                   # apart, naming NaN
    worst = float(array.reshape(-1)[int(np.nanargmax(np.abs(array)))])
    said = f"{worst:.3g} is above" if array.ndim == 0 else f"has an entry of {worst:.3g}, above"
    return (f"{said} {MAX_MAGNITUDE:g}, the largest gain, weight or link weight: the estimator matrices built from it "
            "(A1 of eq. 16, the error system of eq. 14) overflow or lose every other term to rounding")


def checked_event_times(owner, where: str = "") -> list[float]:
    """``owner.event_times()`` (a fault signal's, a wind model's, a radio failure's) as floats, each a finite time
    >= 0 s, or a ScenarioError naming ``where`` and the owner's class.

    The simulator starts a step at each; a NaN failed deep inside it
    ("cannot convert float NaN to integer"), a negative time was ignored.

    >>> class Gust:
    ...     def event_times(self):
    ...         return [2, float("nan")]
    >>> checked_event_times(Gust(), "faults[1][0]: ")
    Traceback (most recent call last):
    ...
    wingwatch.errors.ScenarioError: faults[1][0]: Gust.event_times must give finite times >= 0 s, got [2, nan]
    """
    given = owner.event_times()
    try:
        times = list(given)
    except TypeError:
        times = None
    if times is None or not all(is_number(t) and t >= 0 for t in times):
        raise ScenarioError(f"{where}{type(owner).__name__}.event_times must give finite times >= 0 s, got {given!r}")
    return [float(t) for t in times]


def first_non_finite(values: np.ndarray) -> tuple[int, ...] | None:
    """The index of the first NaN or infinite entry of ``values`` in C order, or None when all are finite.

    For an input of a block, shape (K steps, R runs, N UAVs, channels): the
    earliest step, then the first run, UAV and channel at that step.

    >>> first_non_finite(np.array([[1.0, 2.0], [np.inf, np.nan]])), first_non_finite(np.zeros(3))
    ((1, 0), None)
    """
    bad = ~np.isfinite(values)
    if not bad.any():
        return None
    return tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), bad.shape))


#: Characters a label may not hold: labels become parts of file names (figures), where these break the path.
FILE_NAME_BREAKERS = ("/", "\\", "\0")


def checked_labels(given, count: int, *, name: str, channels: str, default: Sequence[str],
                   error: type[Exception]) -> tuple[str, ...]:
    """The labels ``given`` for ``count`` ``channels`` (``default`` where none are), or raise ``error`` naming ``name``.

    One non-empty string per channel, each once: the labels are the
    coordinates of the results and the figures' legends, where a repeated
    label makes two channels one, and parts of the figures' file names,
    where a path separator (:data:`FILE_NAME_BREAKERS`) breaks the path. A single string is refused: ``'xyz'`` is
    not read as the names x, y, z.
    """
    if isinstance(given, str):
        raise error(f"{name} must be a sequence of {count} names, not the single string {given!r}")
    labels = tuple(given) or tuple(default)
    if len(labels) != count:
        raise error(f"{name} has {len(labels)} names for {count} {channels}")
    blank = [label for label in labels if not (isinstance(label, str) and label.strip())]
    if blank:
        raise error(f"{name} must be non-empty strings, got {blank[0]!r}")
    separated = [label for label in labels if any(mark in label for mark in FILE_NAME_BREAKERS)]
    if separated:
        raise error(f"{name}: {separated[0]!r} holds a '/', a '\\' or a NUL character; labels name figure files "
                    "(fig09_states_X.png), where these break the path")
    repeated = sorted(label for label, times in Counter(labels).items() if times > 1)
    if repeated:
        verb = "names" if len(repeated) == 1 else "name"
        raise error(f"{name} must be unique; {', '.join(map(repr, repeated))} {verb} several {channels}")
    return labels
