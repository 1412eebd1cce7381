"""Communication failures (paper Section 2.2.2 (3)) and what they do to the graph.

A UAV's radio can lose its transmitter, its receiver, or both (transceiver),
for a time window or for good. With Gamma[i, j] = 1 meaning "i receives j"
(eq. 5), the effect on the adjacency matrix is:

- transmitter failure of k: nobody receives k, so column k is zeroed
  (Gamma[i, k] = 0 for all i); k still hears its neighbours;
- receiver failure of k: k receives nobody, so row k is zeroed
  (Gamma[k, j] = 0 for all j); its neighbours still hear k;
- transceiver failure of k: both.

A one-sided failure makes the graph directed. In the estimator the lost
terms are *dropped* from the sum of eq. 10: zeta2_i sums Gamma_ij (zeta1_i -
zeta1_j) over the neighbours i still receives from, so a missing neighbour
contributes nothing, rather than being read as zeta1_j = 0 (which would
leave a spurious Gamma_ij zeta1_i). The receiver of a failed link knows it
has no data (no packets arrive), which is what makes this rule
implementable.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
import scipy.sparse as sp

from wingwatch.errors import ConfigurationError
from wingwatch.values import checked_event_times, is_index, is_number
from wingwatch.topology import Topology, agent_index

__all__ = ["CommunicationFailure", "CommunicationSchedule"]

FailureSide = Literal["transmitter", "receiver", "transceiver"]


#: Why a radio failure of the leader (``{leader}``: how it was named) that leaves the formation is refused.
_LEADER_CANNOT_LEAVE = ("{leader} cannot leave its own formation (there is no leader election): give its radio "
                        "failure an end time, or leave = false")


@dataclass(frozen=True)
class CommunicationFailure:
    """A radio failure of one agent from ``start`` to ``end`` (s); ``end = inf`` is permanent.

    ``agent`` is the UAV's index 0..N-1 or its label (a string), read against
    the graph by the :class:`~wingwatch.simulate.Simulation` (or
    :class:`CommunicationSchedule`) it is given to (:meth:`resolved`).
    ``leave`` says whether the UAV leaves the formation (default: when the
    failure is permanent, see :attr:`leaves_formation`).
    """

    agent: int | str
    kind: FailureSide
    start: float
    end: float = math.inf
    leave: bool | None = None

    def __post_init__(self) -> None:
        if not (is_index(self.agent) or isinstance(self.agent, str)):  # a float failed the run, a bool in numpy
            raise ConfigurationError(f"communication failure agent must be a UAV index (an integer >= 0) or label "
                                     f"(a string), got {self.agent!r}")
        if self.kind not in ("transmitter", "receiver", "transceiver"):
            raise ConfigurationError(f"communication failure kind must be transmitter, receiver or transceiver, "
                                     f"got {self.kind!r}")
        if not (is_number(self.start) and self.start >= 0):
            raise ConfigurationError(f"communication failure start must be a time >= 0 s, got {self.start!r}")
        if not self.end > self.start:
            raise ConfigurationError(f"communication failure end ({self.end}) must be after its start ({self.start})")
        if not (self.leave is None or isinstance(self.leave, (bool, np.bool_))):  # bool("no") is True: it left
            raise ConfigurationError(f"communication failure leave must be True, False or None (leave when the "
                                     f"failure is permanent), got {self.leave!r}")
        if self.agent == 0 and self.leaves_formation:
            raise ConfigurationError(_LEADER_CANNOT_LEAVE.format(leader="the leader (agent 0)"))

    def resolved(self, labels: Sequence[str], where: str = "communication failure") -> "CommunicationFailure":
        """This failure with its agent given by index, a label read in ``labels`` (the formation's, in the order of
        its indices); itself when its agent is an index.

        Raises
        ------
        ConfigurationError
            When ``agent`` is no label of ``labels`` and no index (:func:`~wingwatch.topology.agent_index`'s
            message, beginning with ``where``), or names the leader of a failure that leaves the formation.
        """
        index = agent_index(self.agent, labels, f"{where}.agent", ConfigurationError)
        if index == 0 and self.leaves_formation:  # a label of the leader: say which failure and label
            raise ConfigurationError(f"{where}: " + _LEADER_CANNOT_LEAVE.format(
                leader=f"agent {self.agent!r} is the leader (agent 0), which"))
        return self if index == self.agent and not isinstance(self.agent, str) else dataclasses.replace(
            self, agent=index)

    @property
    def leaves_formation(self) -> bool:
        """Whether the UAV leaves the formation at ``start``.

        The paper's rule (Section 2.2.2 (3)): a node with a partial or
        complete communication failure leaves. By default a permanent failure
        leaves and a temporary one (a time window) does not; ``leave``
        overrides it.
        """
        return self.permanent if self.leave is None else bool(self.leave)

    @property
    def permanent(self) -> bool:
        """True when the radio never recovers."""
        return math.isinf(self.end)

    def active(self, t: float) -> bool:
        """True on [start, end)."""
        return self.start <= t < self.end

    def event_times(self) -> list[float]:
        """The instants (s) at which :meth:`active` changes: ``start`` and, unless permanent, ``end``.

        The simulator re-reads the graph only at these (it starts a block at
        each), so a subclass whose :meth:`active` changes at other times (an
        intermittent outage, docs/failures.md) lists them here.
        """
        return [self.start] + ([] if self.permanent else [self.end])

    def restored_at(self, t: float) -> float:
        """When the radio works again after ``t`` (s): the first of :meth:`event_times` after ``t`` at which the
        failure is no longer in force; inf when none is (a permanent failure)."""
        return min((e for e in self.event_times() if e > t and not self.active(e)), default=math.inf)

    def lost_entries(self, n_agents: int) -> list[tuple[int, int]]:
        """The adjacency entries (i, j) = "i receives j" this failure removes (of an agent given by index:
        :meth:`resolved`)."""
        k = self.agent
        if isinstance(k, str):
            raise ConfigurationError(f"communication failure of agent {k!r}: a label, which names no adjacency entry "
                                     "until read against a graph; give the failure to a Simulation or "
                                     "CommunicationSchedule, or use failure.resolved(topology.labels)")
        entries = []
        if self.kind in ("transmitter", "transceiver"):
            entries += [(i, k) for i in range(n_agents) if i != k]
        if self.kind in ("receiver", "transceiver"):
            entries += [(k, j) for j in range(n_agents) if j != k]
        return entries


def _refuse_unscheduled_pattern(failure: CommunicationFailure) -> None:
    """Refuse (ConfigurationError) a failure whose class overrides ``active`` but not ``event_times``: the graph is
    re-read only at the event times, so its pattern would be ignored between ``start`` and ``end``."""
    kind = type(failure)
    if kind.active is not CommunicationFailure.active and kind.event_times is CommunicationFailure.event_times:
        raise ConfigurationError(f"{kind.__name__} overrides CommunicationFailure.active but not event_times: the "
                                 "graph is re-read only at the times event_times() lists (start and end by default), "
                                 "so its pattern would be ignored; list the instants at which active() changes "
                                 "(docs/failures.md, A communication-failure pattern of your own)")


class CommunicationSchedule:
    """The graph in force at each instant, given the nominal graph and radio failures."""

    def __init__(self, nominal: Topology, failures: list[CommunicationFailure]) -> None:
        failures = [failure.resolved(nominal.labels, f"communication[{k}]") for k, failure in enumerate(failures)]
        for failure in failures:
            _refuse_unscheduled_pattern(failure)
        self.nominal = nominal
        self.failures = failures

    def event_times(self) -> list[float]:
        """Instants (s) at which the graph changes: every failure's :meth:`~CommunicationFailure.event_times`."""
        return sorted({t for k, failure in enumerate(self.failures)
                       for t in checked_event_times(failure, f"communication[{k}]: ")})

    def topology_at(self, t: float) -> Topology:
        """The nominal graph minus the entries lost to failures active at ``t``."""
        active = [f for f in self.failures if f.active(t)]
        if not active:
            return self.nominal
        mask = np.ones((self.nominal.n_agents,) * 2)
        for failure in active:
            for i, j in failure.lost_entries(self.nominal.n_agents):
                mask[i, j] = 0.0
        gamma = sp.csr_array(self.nominal.adjacency_sparse.multiply(mask))
        symmetric = abs(gamma - gamma.T).sum() == 0
        return Topology(gamma, directed=self.nominal.directed or not symmetric,
                        pinning=self.nominal.pinning, labels=self.nominal.labels)
