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
where a worker stopped by it would print a traceback of its own. A spawned
worker is started with SIGINT blocked
(:func:`wingwatch.campaign.cluster._ctrl_c_blocked_in_new_threads`), so
that a Ctrl-C while its interpreter still imports (seconds, before this
set-up runs) stops it neither. Workers of a
cluster given by ``--scheduler`` are not embedded and keep dask's logging
as it is.
"""

from __future__ import annotations

import logging
import signal
from contextlib import contextmanager
from typing import Callable, Iterator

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


#: The logger of tornado's "Exception in callback": a callback of dask's event loop that raised.
CALLBACK_LOGGER = "tornado.application"
#: Loggers of the campaign's own process that log a closing cluster's cancelled work: its scheduler (a graph
#: being sent when Ctrl-C came, the tasks of the workers it removes) and tornado's event loop.
CLOSING_LOGGERS = ("distributed.scheduler", "distributed.core", "distributed.client", CALLBACK_LOGGER)
#: The start of the scheduler's record of a worker removed with the results it held (closing after a Ctrl-C).
LOST_TASKS = "Removing worker "
#: The logger of the nanny, which closes its worker process as the cluster closes.
NANNY_LOGGER = "distributed.nanny"
#: The start of the nanny's record of a worker process that did not close within its time and was killed.
KILLED_ON_CLOSE = "Worker process still alive after "


@contextmanager
def killed_workers_unlogged() -> Iterator[None]:
    """Drop, while the block closes an embedded cluster, the nanny's warning of a worker process it kills as it
    did not close in time (:data:`KILLED_ON_CLOSE`).

    The campaign closes its cluster once it needs nothing more of the
    workers (its batches are stored, or a Ctrl-C stopped it): a spawned
    worker still importing (it holds Ctrl-C off, :func:`dask_setup`) or one
    slow to close on a busy machine has nothing to lose, and the warning
    was one more line after the campaign's own.
    """
    nanny, dropped = logging.getLogger(NANNY_LOGGER), SchedulerClosedFilter(KILLED_ON_CLOSE, "")
    nanny.addFilter(dropped)
    try:
        yield
    finally:
        nanny.removeFilter(dropped)


class CancelledCallbackFilter(logging.Filter):
    """Drops a record whose exception is, or was raised while handling, a ``CancelledError``: a cluster closed
    while batches run (Ctrl-C) cancels its pending comms and the graph it was being sent, which is no error (dask's
    scheduler and tornado's "Exception in callback" logged their tracebacks). Any other exception passes."""

    def __init__(self, errors: tuple[type[BaseException], ...] = ()) -> None:
        super().__init__()
        import asyncio

        self.errors = (asyncio.CancelledError,) + tuple(errors)

    def filter(self, record: logging.LogRecord) -> bool:
        """False (drop) for a record whose exception's chain holds a ``CancelledError`` (or one of ``errors``)."""
        error = record.exc_info[1] if record.exc_info else None
        seen = set()
        while error is not None and id(error) not in seen:
            if isinstance(error, self.errors):
                return False
            seen.add(id(error))
            error = error.__cause__ or error.__context__
        return True


def quiet_shutdown() -> None:
    """Install :class:`SchedulerClosedFilter` on each logger of :data:`SHUTDOWN_RECORDS` and
    :func:`quiet_cancelled_callbacks` (once per process)."""
    for name, (start, end) in SHUTDOWN_RECORDS.items():
        logger = logging.getLogger(name)
        if not any(isinstance(existing, SchedulerClosedFilter) for existing in logger.filters):
            logger.addFilter(SchedulerClosedFilter(start, end))
    quiet_cancelled_callbacks()


@contextmanager
def quiet_closing() -> Iterator[Callable[[], None]]:
    """A function that, called just before an embedded cluster closes, drops from this process's logs the records
    of the work its closing cancels (:data:`CLOSING_LOGGERS`: cancelled comms and graphs, messages to the client
    closed first, workers removed with their results); the filters are removed again when the block ends, so a
    later cluster logs as dask does."""
    installed: list[tuple[logging.Logger, logging.Filter]] = []

    def install() -> None:
        from distributed.comm.core import CommClosedError

        for name in CLOSING_LOGGERS:
            installed.append((logging.getLogger(name), CancelledCallbackFilter((CommClosedError,))))
        installed.append((logging.getLogger("distributed.scheduler"), SchedulerClosedFilter(LOST_TASKS, "")))
        for logger, dropped in installed:
            logger.addFilter(dropped)

    try:
        yield install
    finally:
        for logger, dropped in installed:
            logger.removeFilter(dropped)


def quiet_cancelled_callbacks() -> None:
    """Install :class:`CancelledCallbackFilter` on tornado's callback logger (once per process): in the workers
    and in the campaign's own process, whose scheduler and client close their comms too. Never a reason to log
    (a cancelled callback is no error), so a worker forked later may inherit it."""
    callbacks = logging.getLogger(CALLBACK_LOGGER)
    if not any(isinstance(existing, CancelledCallbackFilter) for existing in callbacks.filters):
        callbacks.addFilter(CancelledCallbackFilter())


def dask_setup(worker) -> None:
    """Called by dask in each worker as it starts: native thread pools of one thread; Ctrl-C ignored (a Ctrl-C
    held off until now, SIGINT being blocked since the worker began, is dropped)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the process's main thread: no handler can be set there
        pass
