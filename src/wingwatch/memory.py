"""What a run holds in memory at its peak, and the check of it against the memory available before the run.

:meth:`wingwatch.simulate.Simulation.memory_estimate` counts, by name, the
variables a run records (from the shapes the run allocates its arrays from,
:meth:`~wingwatch.simulate.Simulation.recorded_channels`) and the
supervisors' outputs, and besides them what the run holds while it goes
(a block's buffers, the state and graph of every UAV, recorded or not, a
supervisor's logs). ``wingwatch run`` adds what it
needs after the run (writing the file, the metrics, the figure processes).
Both refuse, before anything is simulated, a peak beyond the memory
available: the record arrays are taken from the system only as they fill,
so such a run would otherwise start, and fail or be killed partway.

The memory available (:func:`memory_limit`) is the least of what the system
has available and what the limits put on the process leave it: its
address-space and data limits (``ulimit -v``, ``ulimit -d``) and the memory
limit of its control group (a container's, a batch job's), each less what
the process, or the group, already holds. A cluster's limits are far below
the machine's memory, and a run refused or failing under one of them must
say which to raise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wingwatch.errors import RecordMemoryError

__all__ = ["MemoryEstimate", "MemoryLimit", "check_memory", "available_memory", "memory_limit", "zeroed_records",
           "size_text", "leader_only_text", "SYSTEM", "ADDRESS_SPACE", "DATA_SEGMENT", "CGROUP_ROOT", "PROC_CGROUP"]

#: Where the control groups are mounted, and the file naming the process's own (lines "id:controllers:path").
CGROUP_ROOT = Path("/sys/fs/cgroup")
PROC_CGROUP = Path("/proc/self/cgroup")

#: Of each cgroup version: the directory of its memory hierarchy under CGROUP_ROOT, a group's limit file, its usage
#: file, and the key in its memory.stat of the page cache the kernel reclaims before it runs out (usage counts it).
_CGROUP_MEMORY_FILES = {"v2": ("", "memory.max", "memory.current", "inactive_file"),
                       "v1": ("memory", "memory.limit_in_bytes", "memory.usage_in_bytes", "total_inactive_file")}

#: A cgroup v1 limit at or above this is no limit (unlimited reads 2**63 less a page).
_CGROUP_V1_UNLIMITED = 2 ** 62

#: What sets the memory available, as the messages name it after "... of memory available".
SYSTEM = "on the system"
ADDRESS_SPACE = "under the process's address-space limit (ulimit -v, RLIMIT_AS)"
DATA_SEGMENT = "under the process's data-segment limit (ulimit -d, RLIMIT_DATA)"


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
        text = (f"{size_text(self.peak)} at its peak: {size_text(self.records)} of records "
                f"({_largest(self.variables, largest)})")
        if self.working:
            text += f" and {size_text(sum(self.working.values()))} besides ({_largest(self.working, largest)})"
        return text


@dataclass(frozen=True, order=True)
class MemoryLimit:
    """Bytes of memory the process can take now, and the limit that sets them.

    Parameters
    ----------
    available : int
        Bytes the process can take now (0 if it already holds more than the limit).
    limit : str
        What sets them, as a message names it after "of memory available"
        (:data:`SYSTEM`, :data:`ADDRESS_SPACE`, ...): what a user raises.
    """

    available: int
    limit: str = field(compare=False)

    def __str__(self) -> str:
        """The bytes and their limit: 1.9 GB of memory available under the process's address-space limit (...)."""
        return f"{size_text(self.available)} of memory available {self.limit}"


def memory_limit() -> MemoryLimit:
    """The least memory of: the system's available, and what the process's and its control group's limits leave.

    Each limit counts less what is held under it already: RLIMIT_AS less
    the process's virtual memory (psutil's ``vms``), RLIMIT_DATA less its
    data segment (``data``, else ``vms``), a control group's limit less its
    usage without the page cache the kernel reclaims first (the group's and
    each enclosing group's: a batch job's limit is set above its steps').

    Returns
    -------
    MemoryLimit
        The least bytes available, and the limit that sets them ("on the
        system" where no limit on the process leaves less).
    """
    limits = [MemoryLimit(_system_available(), SYSTEM), _rlimit_room("RLIMIT_AS", "vms", ADDRESS_SPACE),
              _rlimit_room("RLIMIT_DATA", "data", DATA_SEGMENT), _cgroup_room()]
    return min(limit for limit in limits if limit is not None)


def available_memory() -> int:
    """Bytes of memory the process can take now: :func:`memory_limit`'s."""
    return memory_limit().available


def zeroed_records(name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 record array of zeros, refused as a :class:`~wingwatch.errors.RecordMemoryError` naming it.

    :func:`check_memory` counts a run's peak before the run, but the
    allocation can still fail (what others took meanwhile, a limit the
    check cannot read): numpy's bare MemoryError becomes the refusal's
    error, which names the array (``name``, ``shape``), its size and the
    memory available, with the same remedies.

    Parameters
    ----------
    name : str
        The recorded variable, for the message ("x").
    shape : tuple of int
        The array's shape (records, runs, agents[, channels]).

    Raises
    ------
    RecordMemoryError
        The system refused the array's ``8 * prod(shape)`` bytes.
    """
    try:
        return np.zeros(shape)
    except MemoryError:
        raise RecordMemoryError(f"the record array {name} of shape {shape} ({size_text(8 * math.prod(shape))}) "
                                f"could not be allocated, with {memory_limit()}") from None


def check_memory(estimate: MemoryEstimate, subject: str,
                 leader_peak: Callable[[], tuple[int, int] | None] | None = None) -> None:
    """Refuse (:class:`~wingwatch.errors.RecordMemoryError`) a peak beyond :func:`memory_limit`, naming the limit.

    Parameters
    ----------
    estimate : MemoryEstimate
        What the run (or the command) holds at its peak.
    subject : str
        What needs it, for the message ("this run (40000 records x 3 run(s) x 500 UAVs)").
    leader_peak : callable, optional
        The peak (bytes) of the same run recording only the leader and the
        bytes that saves, or None where ``record_agents`` would not help:
        called only to refuse, for the remedy
        (:meth:`~wingwatch.simulate.Simulation.fewer_agents_peak`).
    """
    limit = memory_limit()
    if estimate.peak > limit.available:
        leader = None if leader_peak is None else leader_peak()
        raise RecordMemoryError(f"{subject} needs {estimate.describe()}, more than the {limit}",
                                None if leader is None else leader_only_text(*leader))


def leader_only_text(peak: int, saved: int) -> str:
    """What a run recording only the leader needs, for the remedy naming ``record_agents``: "12 MB at its peak,
    3.4 GB less" (``peak`` and ``saved`` in bytes)."""
    return f"{size_text(peak)} at its peak, {size_text(saved)} less"


def _system_available() -> int:
    """Bytes of memory the system can give now without swapping (psutil's ``available``)."""
    import psutil

    return int(psutil.virtual_memory().available)


def _rlimit_room(name: str, held: str, limit: str) -> MemoryLimit | None:
    """What the soft limit ``resource.<name>`` leaves above the process's ``held`` bytes (a field of psutil's
    ``memory_info()``, ``vms`` where the platform has no such field); None where it is unlimited or unknown."""
    try:
        import resource
    except ImportError:  # Windows: no resource limits
        return None
    if not hasattr(resource, name):
        return None
    soft, _ = resource.getrlimit(getattr(resource, name))
    if soft == resource.RLIM_INFINITY or soft < 0:
        return None
    import psutil

    info = psutil.Process().memory_info()
    return MemoryLimit(max(soft - int(getattr(info, held, info.vms)), 0), limit)


def _cgroup_room() -> MemoryLimit | None:
    """The least room a memory limit of the process's control groups (:data:`PROC_CGROUP`) leaves, naming the
    limit's file; None outside Linux or where no group has a limit."""
    try:
        lines = PROC_CGROUP.read_text(encoding="utf-8").splitlines()
    except OSError:
        return None
    rooms = []
    for line in lines:
        if line.count(":") < 2:  # not "id:controllers:path"
            continue
        _, controllers, path = line.split(":", 2)
        version = "v2" if not controllers else "v1" if "memory" in controllers.split(",") else None
        if version is not None:
            rooms += _cgroup_tree_rooms(_CGROUP_MEMORY_FILES[version], path)
    return min(rooms, default=None)


def _cgroup_tree_rooms(files: tuple[str, str, str, str], path: str) -> list[MemoryLimit]:
    """The room each limit leaves from the group at ``path`` up to its hierarchy's root (``files``, of
    :data:`_CGROUP_MEMORY_FILES`); a container mounts its own group as the root, not at ``path``."""
    hierarchy, limit_name, usage_name, cache_key = files
    root = CGROUP_ROOT / hierarchy
    group = root / path.lstrip("/")
    group = group if group.is_dir() else root
    rooms = []
    while True:
        limit, usage = _cgroup_value(group / limit_name), _cgroup_value(group / usage_name)
        if limit is not None and limit < _CGROUP_V1_UNLIMITED and usage is not None:
            held = usage - _cgroup_stat(group / "memory.stat").get(cache_key, 0)
            rooms.append(MemoryLimit(max(limit - held, 0), f"under the memory limit of the process's control group "
                                                           f"({group / limit_name}: a container's, a batch job's)"))
        if group == root:
            return rooms
        group = group.parent


def _cgroup_value(path: Path) -> int | None:
    """The bytes a cgroup file holds; None for "max" (no limit) or a file absent or unreadable."""
    try:
        text = path.read_text(encoding="utf-8").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _cgroup_stat(path: Path) -> dict[str, int]:
    """A cgroup's memory.stat, bytes by key ({} if absent)."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return {}
    return {key: int(value) for key, value in (line.split() for line in lines if line.count(" ") == 1)}


def _summed(first: Mapping[str, int], second: Mapping[str, int]) -> dict[str, int]:
    total = dict(first)
    for name, size in second.items():
        total[name] = total.get(name, 0) + size
    return total


def _largest(sizes: Mapping[str, int], count: int) -> str:
    """The ``count`` largest entries of ``sizes`` (those of 0 bytes left out), "x 3 GB, f 1 GB", and how many more."""
    ranked = sorted(((name, size) for name, size in sizes.items() if size), key=lambda item: -item[1])
    text = ", ".join(f"{name} {size_text(size)}" for name, size in ranked[:count])
    return text + (f", {len(ranked) - count} more" if len(ranked) > count else "")


def size_text(size: float) -> str:
    """Bytes in the largest decimal unit that keeps a digit before the point: "3.2 GB", "25.6 kB"."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size:.0f} bytes"
