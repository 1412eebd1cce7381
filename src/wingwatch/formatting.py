"""Numbers as the design's and the error system's messages and reports print them.

``format(-0.0, "g")`` is ``"-0"``, and a negated zero option (the disk
centre, "of -0") or a real part rounded by the solver to -0.0 (a polygon
corner ``-0-0.04751j``) printed that way. Every number in the design's
messages and reports, and every eigenvalue and pole of
:meth:`~wingwatch.estimator.ErrorSystem.report`, goes through :func:`number`
or :func:`complex_number`, which print such a zero as ``0``. Outside
``design/``, so that the estimator, which the design imports, may use it.
Events that name UAVs name at most a few through :func:`listed`.
"""

from __future__ import annotations

import math

__all__ = ["number", "complex_number", "bound_number", "counted", "numbered", "setting_value", "distinct_numbers",
           "listed", "and_listed", "LISTED_LIMIT"]

#: Most items a message names before it counts the rest (a reconfiguration, the agents cut off from the leader).
LISTED_LIMIT = 8


def number(value: float, spec: str = "g") -> str:
    """``format(value, spec)``, with a negative zero (or a negative number that rounds to 0) printed as 0.

    Examples
    --------
    >>> number(-0.0), number(-0.0001, ".2f"), number(-2.5), number(0.1234567, ".3g")
    ('0', '0.00', '-2.5', '0.123')
    """
    text = format(float(value), spec)
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def distinct_numbers(before: float, after: float, digits: int = 4) -> tuple[str, str]:
    """``before`` and ``after`` to ``digits`` significant digits, or to the fewest more that tell them apart.

    For a value that changed by less than its printed digits show: a
    recomputed detection threshold logged as "J_th 0.001035 -> 0.001035".
    Equal values (to 17 digits) print alike.

    Examples
    --------
    >>> distinct_numbers(0.5976, 0.1234), distinct_numbers(0.0010351, 0.0010348), distinct_numbers(1.0, 1.0)
    (('0.5976', '0.1234'), ('0.0010351', '0.0010348'), ('1', '1'))
    """
    for shown in range(digits, 18):
        texts = number(before, f".{shown}g"), number(after, f".{shown}g")
        if texts[0] != texts[1]:
            return texts
    return texts


def complex_number(value: complex, spec: str = ".4g", real_alone: bool = False) -> str:
    """``a+bj`` with both parts formatted by :func:`number`; just ``a`` for a real value if ``real_alone``.

    Examples
    --------
    >>> complex_number(complex(-0.0, -0.04751)), complex_number(2 - 0j), complex_number(2, real_alone=True)
    ('0-0.04751j', '2+0j', '2')
    """
    z = complex(value)
    real, imag = number(z.real, spec), number(z.imag, spec)
    if real_alone and z.imag == 0:
        return real
    return f"{real}{imag if imag.startswith('-') else '+' + imag}j"


def counted(count: int, thing: str) -> str:
    """``count`` and ``thing``, plural but for one.

    >>> counted(1, "link"), counted(4, "state")
    ('1 link', '4 states')
    """
    return f"{count} {thing}" + ("" if count == 1 else "s")


def numbered(count: int, thing: str) -> str:
    """``count`` things (:func:`counted`) and the indices they go by, for the message of an index out of range:
    a user who gave channel 1 of a model with one learns that indices start at 0.

    >>> numbered(1, "fault channel"), numbered(4, "agent"), numbered(0, "input")
    ('1 fault channel, numbered 0', '4 agents, numbered 0 to 3', '0 inputs')
    """
    if count < 1:
        return counted(count, thing)
    return f"{counted(count, thing)}, numbered 0" + (f" to {count - 1}" if count > 1 else "")


def setting_value(value) -> str:
    """A setting's value for a message: a number as ``%g`` (no float noise), anything else as its repr.

    >>> setting_value(0.1 + 0.2), setting_value(0), setting_value("SCS"), setting_value(None), setting_value(True)
    ('0.3', '0', "'SCS'", 'None', 'True')
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{value:g}"
    return repr(value)


def bound_number(value: float, digits: int = 4) -> str:
    """A positive upper bound to ``digits`` significant digits, rounded up: the text never reads below the value.

    Rounding to nearest would print a bound of 28.904 as 28.9, below gains of norm 28.903 it bounds.

    Examples
    --------
    >>> bound_number(28.904), bound_number(28.90625), bound_number(200.0), bound_number(0.012341)
    ('28.91', '28.91', '200', '0.01235')
    """
    step = 10.0 ** (math.floor(math.log10(value)) - digits + 1)
    return number(math.ceil(value / step) * step, f".{digits}g")


def and_listed(items) -> str:
    """``items`` as a sentence lists them: ``a``, ``a and b``, ``a, b and c`` (every one; :func:`listed` counts
    those beyond a limit).

    Examples
    --------
    >>> and_listed(["A"]), and_listed(["A", "B"]), and_listed(["A", "B", "E"])
    ('A', 'A and B', 'A, B and E')
    """
    items = list(items)
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} and {items[-1]}"


def listed(items, limit: int = LISTED_LIMIT) -> str:
    """``items`` joined by commas, the first ``limit`` of them and a count of the rest.

    Examples
    --------
    >>> listed(["F1", "F2", "F3"], 2), listed(["F1"])
    ('F1, F2 and 1 more', 'F1')
    """
    items = list(items)
    shown = ", ".join(items[:limit])
    return shown + (f" and {len(items) - limit} more" if len(items) > limit else "")
