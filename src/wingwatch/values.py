"""Tests of the values users give: a finite real number, an index.

Shared by the modules that check their inputs (signals, actuators,
communication failures, supervisors, the health monitor), so that each
refuses a bool, a NaN or a float index the same way.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["is_number", "is_index"]


def is_number(value) -> bool:
    """True for a finite real number (not a bool).

    >>> is_number(2), is_number(float("nan")), is_number(True), is_number("3")
    (True, False, False, False)
    """
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and bool(np.isfinite(value))


def is_index(value, size: float = np.inf) -> bool:
    """True for an integer in 0..size-1 (not a bool).

    >>> is_index(2, 4), is_index(4, 4), is_index(True), is_index(1.0)
    (True, False, False, False)
    """
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and 0 <= value < size
