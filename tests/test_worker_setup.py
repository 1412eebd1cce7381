"""The set-up every embedded campaign worker runs (wingwatch.campaign.worker_setup)."""

from __future__ import annotations

import logging

import pytest

from wingwatch.campaign.cluster import local_cluster
from wingwatch.campaign.worker_setup import HEARTBEAT_FAILURE, WORKER_LOGGER, SchedulerClosedFilter, quiet_shutdown


@pytest.fixture()
def worker_logger():
    """dask's worker logger without wingwatch's filter, restored afterwards."""
    logger = logging.getLogger(WORKER_LOGGER)
    kept = list(logger.filters)
    for existing in kept:
        logger.removeFilter(existing)
    yield logger
    for existing in list(logger.filters):
        logger.removeFilter(existing)
    for existing in kept:
        logger.addFilter(existing)


def test_only_the_heartbeat_failure_at_shutdown_is_dropped(worker_logger, caplog):
    quiet_shutdown()
    quiet_shutdown()  # a worker restarted in the same process must not stack filters
    assert sum(isinstance(f, SchedulerClosedFilter) for f in worker_logger.filters) == 1
    with caplog.at_level(logging.DEBUG, logger=WORKER_LOGGER):
        try:
            raise OSError("Stream is closed")
        except OSError:
            worker_logger.exception(f"{HEARTBEAT_FAILURE}.")  # as dask's Worker.heartbeat logs it
        worker_logger.error("Compute Failed")
        worker_logger.warning("Heartbeat to scheduler failed")
    assert [record.getMessage() for record in caplog.records] == ["Compute Failed", "Heartbeat to scheduler failed"]


def test_without_the_filter_the_record_is_logged(worker_logger, caplog):
    """The test above can fail: the same record passes when the filter is not installed."""
    with caplog.at_level(logging.DEBUG, logger=WORKER_LOGGER):
        worker_logger.error(f"{HEARTBEAT_FAILURE}.")
    assert [record.getMessage() for record in caplog.records] == [f"{HEARTBEAT_FAILURE}."]


def _has_filter() -> bool:
    return any(isinstance(f, SchedulerClosedFilter) for f in logging.getLogger(WORKER_LOGGER).filters)


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_embedded_workers_get_the_filter_only_when_the_cluster_is_about_to_close(worker_logger, start_method):
    """While the campaign runs, a failed heartbeat (a stalled scheduler) is still logged; connect's exit installs
    the filter on every worker just before the cluster closes."""
    import wingwatch.campaign.cluster as cluster_module

    assert not _has_filter()  # so that a forked worker cannot have inherited it from this process
    seen = []
    with local_cluster(1, start_method) as cluster:
        from distributed import Client

        with Client(cluster) as client:
            assert set(client.run(_has_filter).values()) == {False}
            cluster_module.quiet_shutdown_of(client)
            assert set(client.run(_has_filter).values()) == {True}
    with cluster_module.connect(1, None, None, start_method) as (client, _, _):
        assert set(client.run(_has_filter).values()) == {False}
        original = client.run
        client.run = lambda function, *args, **kwargs: seen.append(function) or original(function, *args, **kwargs)
    assert quiet_shutdown in seen


def test_a_cancelled_callback_of_the_event_loop_is_dropped_and_any_other_exception_passes(caplog):
    """A Ctrl-C closes the cluster while batches run: tornado logged "Exception in callback" with a CancelledError
    traceback (the test of the terminal's Ctrl-C failed on it now and then)."""
    import asyncio

    from wingwatch.campaign.worker_setup import CALLBACK_LOGGER, CancelledCallbackFilter

    logger = logging.getLogger(CALLBACK_LOGGER)
    kept = list(logger.filters)
    try:
        quiet_shutdown()
        quiet_shutdown()
        assert sum(isinstance(f, CancelledCallbackFilter) for f in logger.filters) == 1
        with caplog.at_level(logging.DEBUG, logger=CALLBACK_LOGGER):
            for error in (asyncio.CancelledError(), OSError("Stream is closed")):
                try:
                    raise error
                except BaseException:  # noqa: BLE001 - as tornado's ioloop logs a callback's exception
                    logger.exception("Exception in callback %r", "comm")
        assert [record.exc_info[0] for record in caplog.records] == [OSError]
    finally:
        for existing in list(logger.filters):
            logger.removeFilter(existing)
        for existing in kept:
            logger.addFilter(existing)


def test_while_a_cluster_closes_this_process_drops_its_cancelled_work_and_logs_as_dask_does_after(caplog):
    """After a Ctrl-C the scheduler of the campaign's own process logged a CancelledError traceback (the graph it
    was being sent) and "Removing worker ... lose already computed task(s)" as the cluster closed."""
    import asyncio

    from wingwatch.campaign.worker_setup import LOST_TASKS, quiet_closing

    scheduler = logging.getLogger("distributed.scheduler")
    before = list(scheduler.filters)

    def log_all():
        try:
            try:
                raise asyncio.CancelledError()
            except asyncio.CancelledError:
                raise OSError("comm closed")  # raised while handling the cancellation: part of its chain
        except OSError:
            scheduler.exception("update_graph")
        try:
            from distributed.comm.core import CommClosedError

            raise CommClosedError("Comm <TCP (closed) Scheduler->Client> already closed.")
        except CommClosedError:  # the client closes before the scheduler
            scheduler.critical("Closed comm <BatchedSend: closed> while trying to write", exc_info=True)
        scheduler.warning(f"{LOST_TASKS}'tcp://127.0.0.1:1' caused the cluster to lose already computed task(s)")
        scheduler.error("Compute Failed")

    with caplog.at_level(logging.DEBUG, logger="distributed.scheduler"):
        with quiet_closing() as quiet:
            log_all()  # before the close: everything is logged
            quiet()
            log_all()
        log_all()  # after it: as dask does again
    messages = [record.getMessage() for record in caplog.records]
    assert messages.count("update_graph") == 2 and messages.count("Compute Failed") == 3
    assert messages.count("Closed comm <BatchedSend: closed> while trying to write") == 2
    assert sum(message.startswith(LOST_TASKS) for message in messages) == 2
    assert scheduler.filters == before


def test_the_nanny_s_record_of_a_worker_killed_on_close_is_dropped_only_while_the_cluster_closes(caplog):
    """A spawned worker still importing when a Ctrl-C closed its cluster was killed by its nanny, which logged
    "Worker process still alive after 4.0 seconds, killing" after the campaign's line; its other records pass,
    and that one too outside the close."""
    from wingwatch.campaign.worker_setup import NANNY_LOGGER, killed_workers_unlogged

    nanny = logging.getLogger(NANNY_LOGGER)
    killed = "Worker process still alive after 4.0 seconds, killing"
    with caplog.at_level(logging.INFO, logger=NANNY_LOGGER):
        with killed_workers_unlogged():
            nanny.warning(killed)
            nanny.warning("Restarting worker")
        nanny.warning(killed)
    assert [record.getMessage() for record in caplog.records] == ["Restarting worker", killed]
