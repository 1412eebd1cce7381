"""Set-up of every embedded worker process (a dask preload): one thread for BLAS and OpenMP; its quiet shutdown.

A spawned worker gets one thread from the environment
(:data:`~wingwatch.campaign.cluster.WORKER_ENVIRONMENT`) when it loads
numpy; a forked one inherits the libraries as this process loaded them, with
a thread pool per core, so their pools are limited here. With one worker per
core, a second thread per worker would only take turns with another worker.

The embedded cluster's scheduler lives in the campaign's own process, and it
closes when the campaign ends. A worker whose heartbeat is under way at
that moment logs dask's "Failed to communicate with scheduler during
heartbeat" with a 40-line traceback after a campaign that succeeded (a
known race of dask's shutdown, seen here about once in a few dozen
campaigns). Just before it closes the cluster, the campaign has its
workers drop that record (:func:`quiet_shutdown`, called through
:func:`wingwatch.campaign.cluster.quiet_shutdown_of`); before then it is
logged, since dask logs it for any failed heartbeat, a stalled scheduler's
included. A campaign that stops early
(Ctrl-C, an error) closes its cluster while batches run: each worker then
logs "Async instruction for <Task cancelled ...> ended with CancelledError"
for each, which is dropped the same way. Every other record of the worker's
logs passes. A worker ignores Ctrl-C (SIGINT, which a terminal sends to the
whole process group): the campaign's process stops and closes the cluster,
where a worker stopped by it would print a traceback of its own. Workers of a
cluster given by ``--scheduler`` are not embedded and keep dask's logging
as it is.
"""

from __future__ import annotations

import logging
import signal

#: The start of the record dask's worker logs when its heartbeat cannot reach the scheduler.
HEARTBEAT_FAILURE = "Failed to communicate with scheduler during heartbeat"
#: The logger that writes it.
WORKER_LOGGER = "distributed.worker"
#: The logger of the record of a batch cancelled as its worker closes.
STATE_MACHINE_LOGGER = "distributed.worker.state_machine"
#: Per logger, (start, end) of the records dropped at shutdown (a logger's filters see only its own records).
SHUTDOWN_RECORDS = {WORKER_LOGGER: (HEARTBEAT_FAILURE, ""),
                    STATE_MACHINE_LOGGER: ("Async instruction for ", "ended with CancelledError")}


class SchedulerClosedFilter(logging.Filter):
    """Drops a record an embedded worker logs when the campaign closes its scheduler.

    Parameters
    ----------
    start, end : str
        The dropped record's message starts with ``start`` and ends with ``end``
        (default: the heartbeat failure).
    """

    def __init__(self, start: str = HEARTBEAT_FAILURE, end: str = "") -> None:
        super().__init__()
        self.start, self.end = start, end

    def filter(self, record: logging.LogRecord) -> bool:
        """False (drop) for that record only."""
        message = record.getMessage()
        return not (message.startswith(self.start) and message.endswith(self.end))


def quiet_shutdown() -> None:
    """Install :class:`SchedulerClosedFilter` on each logger of :data:`SHUTDOWN_RECORDS` (once per process)."""
    for name, (start, end) in SHUTDOWN_RECORDS.items():
        logger = logging.getLogger(name)
        if not any(isinstance(existing, SchedulerClosedFilter) for existing in logger.filters):
            logger.addFilter(SchedulerClosedFilter(start, end))


def dask_setup(worker) -> None:
    """Called by dask in each worker as it starts: native thread pools of one thread; Ctrl-C ignored."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the process's main thread: no handler can be set there
        pass
