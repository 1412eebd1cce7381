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
included. Every other record of the worker's logs passes. Workers of a
cluster given by ``--scheduler`` are not embedded and keep dask's logging
as it is.
"""

from __future__ import annotations

import logging

#: The start of the record dask's worker logs when its heartbeat cannot reach the scheduler.
HEARTBEAT_FAILURE = "Failed to communicate with scheduler during heartbeat"
#: The logger that writes it.
WORKER_LOGGER = "distributed.worker"


class SchedulerClosedFilter(logging.Filter):
    """Drops the heartbeat failure an embedded worker logs when the campaign closes its scheduler."""

    def filter(self, record: logging.LogRecord) -> bool:
        """False (drop) for the heartbeat-failure record only."""
        return not record.getMessage().startswith(HEARTBEAT_FAILURE)


def quiet_shutdown() -> None:
    """Install :class:`SchedulerClosedFilter` on dask's worker logger (once per process)."""
    logger = logging.getLogger(WORKER_LOGGER)
    if not any(isinstance(existing, SchedulerClosedFilter) for existing in logger.filters):
        logger.addFilter(SchedulerClosedFilter())


def dask_setup(worker) -> None:
    """Called by dask in each worker as it starts: native thread pools of one thread."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
