"""What a run holds in memory at its peak, and the check of it against the memory available before the run.

:meth:`wingwatch.simulate.Simulation.memory_estimate` counts, by name, the
variables a run records (from the shapes the run allocates its arrays from,
:meth:`~wingwatch.simulate.Simulation.recorded_channels`) and the
supervisors' outputs, and besides them what the run holds while it goes
(a block's buffers, a supervisor's logs). ``wingwatch run`` adds what it
needs after the run (writing the file, the metrics, the figure processes).
Both refuse, before anything is simulated, a peak beyond the memory
available: the record arrays are taken from the system only as they fill,
so such a run would otherwise start, and fail or be killed partway.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from wingwatch.errors import RecordMemoryError

__all__ = ["MemoryEstimate", "check_memory", "available_memory"]


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes held at a peak: the results' variables by name, and what is held besides them by what holds it.

    Parameters
    ----------
    variables : mapping of str to int
        Bytes of each variable of the results that grows with the run (its
        ``nbytes`` in the Dataset returned).
    working : mapping of str to int
        Bytes held at the peak besides the variables, by a description of
        what holds them ("block buffers").
    """

    variables: Mapping[str, int] = field(default_factory=dict)
    working: Mapping[str, int] = field(default_factory=dict)

    @property
    def records(self) -> int:
        """Bytes of the variables."""
        return sum(self.variables.values())

    @property
    def peak(self) -> int:
        """Bytes of the variables and of what is held besides them."""
        return self.records + sum(self.working.values())

    def __add__(self, other: MemoryEstimate) -> MemoryEstimate:
        """Both held at once (a name in both counts twice)."""
        return MemoryEstimate(_summed(self.variables, other.variables), _summed(self.working, other.working))

    def with_working(self, working: Mapping[str, int]) -> MemoryEstimate:
        """This estimate with ``working`` (bytes by what holds them) held besides."""
        return self + MemoryEstimate({}, working)

    def describe(self, largest: int = 4) -> str:
        """The peak, with the ``largest`` variables and the things held besides, largest first.

        >>> MemoryEstimate({"x": 3 * 10**9, "f": 10**9}, {"block buffers": 10**8}).describe()
        '4.1 GB at its peak: 4 GB of records (x 3 GB, f 1 GB) and 100 MB besides (block buffers 100 MB)'
        """
        text = f"{_size(self.peak)} at its peak: {_size(self.records)} of records ({_largest(self.variables, largest)})"
        if self.working:
            text += f" and {_size(sum(self.working.values()))} besides ({_largest(self.working, largest)})"
        return text


def available_memory() -> int:
    """Bytes of memory the system can give this process now without swapping (psutil's ``available``)."""
    import psutil

    return int(psutil.virtual_memory().available)


def check_memory(estimate: MemoryEstimate, subject: str) -> None:
    """Refuse (:class:`~wingwatch.errors.RecordMemoryError`) a peak beyond :func:`available_memory`.

    Parameters
    ----------
    estimate : MemoryEstimate
        What the run (or the command) holds at its peak.
    subject : str
        What needs it, for the message ("this run (40000 records x 3 run(s) x 500 UAVs)").
    """
    available = available_memory()
    if estimate.peak > available:
        raise RecordMemoryError(f"{subject} needs {estimate.describe()}, more than the {_size(available)} of memory "
                                "available")


def _summed(first: Mapping[str, int], second: Mapping[str, int]) -> dict[str, int]:
    total = dict(first)
    for name, size in second.items():
        total[name] = total.get(name, 0) + size
    return total


def _largest(sizes: Mapping[str, int], count: int) -> str:
    """The ``count`` largest entries of ``sizes`` (those of 0 bytes left out), "x 3 GB, f 1 GB", and how many more."""
    ranked = sorted(((name, size) for name, size in sizes.items() if size), key=lambda item: -item[1])
    text = ", ".join(f"{name} {_size(size)}" for name, size in ranked[:count])
    return text + (f", {len(ranked) - count} more" if len(ranked) > count else "")


def _size(size: float) -> str:
    """Bytes in the largest decimal unit that keeps a digit before the point: "3.2 GB", "25.6 kB"."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size:.0f} bytes"
