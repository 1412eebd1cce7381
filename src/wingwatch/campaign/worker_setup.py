"""Set-up of every embedded worker process (a dask preload): one thread for BLAS and OpenMP.

A spawned worker gets this from the environment
(:data:`~wingwatch.campaign.cluster.WORKER_ENVIRONMENT`) when it loads
numpy; a forked one inherits the libraries as this process loaded them, with
a thread pool per core, so their pools are limited here. With one worker per
core, a second thread per worker would only take turns with another worker.
"""

from __future__ import annotations


def dask_setup(worker) -> None:
    """Called by dask in each worker as it starts; limits the native thread pools to one thread."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
