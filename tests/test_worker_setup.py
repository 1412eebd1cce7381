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
