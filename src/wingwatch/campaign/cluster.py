"""The embedded LocalCluster, how its worker processes start, and connecting to a cluster.

A worker process can start in three ways (``start_method``, dask's
``distributed.worker.multiprocessing-method``):

- ``"fork"``: a copy of this process. It has wingwatch, xarray and numba
  imported and, since :func:`~wingwatch.campaign.execute.run_campaign`
  simulates one output sample here before starting the cluster, the compiled
  kernels loaded: a worker is ready about 0.1 s after the cluster starts
  instead of 2-3 s, and it ends without an interpreter shutdown (closing the
  cluster: about 0.05 s instead of 0.4-0.8 s). A fork copies only the thread
  that calls it, with every lock as it was: a lock that another thread of
  this process held at that instant stays locked in the copy for ever.
- ``"spawn"``: a fresh interpreter, which imports everything again (dask's
  default; safe whatever the calling process runs).
- ``"forkserver"``: forked from a server process that dask starts with its
  own imports (distributed, numpy, pandas); wingwatch is imported by each
  worker. Safe; about as slow to start as spawn.

``"auto"`` (the default) forks when that is safe: on Linux (macOS's system
libraries do not survive a fork), when the calling process runs no thread but
its main thread (so no lock can be held elsewhere: threads a notebook or an
application started, or those of a cluster still open, make it spawn), and
when the process is small beside a worker's memory share (a forked worker's
resident memory starts as the parent's and counts against the worker's
memory limit). Otherwise it spawns. The threads dask itself starts for the
cluster remain while the workers are forked; they take a lock a worker needs
only to write a warning to a stream. As a safety net, forked workers that are not all up within
:data:`FORK_START_TIMEOUT` (they take about 0.2 s) are taken for workers
stuck on such a lock, and the cluster is started again with spawned workers
(a warning says so): a worker forked from a test process whose other cluster
was logging once hung on the lock of the stream it logged to. A worker that
dies is restarted by spawning, whatever the method: the restart comes at a
moment when the threads of this process are busy.

Every embedded worker runs :mod:`wingwatch.campaign.worker_setup` (one thread
for BLAS and OpenMP: a forked worker inherits the parent's thread pools), and
just before the campaign closes the cluster :func:`quiet_shutdown_of` spares
the workers dask's heartbeat traceback of the closing scheduler. A Ctrl-C
while the cluster starts is held for at most :data:`INTERRUPTED_START_GRACE`
(a forked start ends within it), then the worker processes started are
stopped, and one while its client connects until it has connected; the
cluster is then closed and the campaign stops; the embedded cluster always
closes within :data:`CLOSE_TIMEOUT`. Its
worker processes start with SIGINT blocked
(:func:`_ctrl_c_blocked_in_new_threads`): a spawned one imports for seconds
before its set-up ignores Ctrl-C, and the campaign's process owns it.
"""

from __future__ import annotations

import copy
import numbers
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from wingwatch.errors import ClusterError, ScenarioError, caller_stacklevel
from wingwatch.machine import available_cores

__all__ = ["START_METHODS", "WORKER_ENVIRONMENT", "EMBEDDED_CLUSTER_CONFIG", "default_workers", "local_cluster",
           "worker_start_method", "check_scheduler_address"]

#: Accepted values of ``start_method``.
START_METHODS = ("auto", "fork", "forkserver", "spawn")

#: Environment of embedded worker processes: one thread each for numba and BLAS (one worker per core).
WORKER_ENVIRONMENT = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                      "OPENBLAS_NUM_THREADS": "1"}

#: ``auto`` forks only while this process's resident memory is below this fraction of a worker's share.
FORK_MEMORY_FRACTION = 0.25

#: Seconds within which forked workers must be up (they take about 0.2 s) before the cluster is spawned instead.
FORK_START_TIMEOUT = 15.0

#: Seconds within which spawned workers must be up (they take 2-3 s here; a slow shared filesystem takes longer).
SPAWN_START_TIMEOUT = 300.0

#: Seconds a Ctrl-C held while the embedded cluster starts its workers waits for the start to end before the worker
#: processes started are stopped, which ends it: long enough for forked workers (about 0.2 s), which then close
#: as a started cluster does; spawned ones take 2-9 s, and are stopped.
INTERRUPTED_START_GRACE = 0.5

#: Seconds a Ctrl-C held while the client of the started cluster connects (a fraction of a second) waits for it.
INTERRUPTED_CONNECT_GRACE = 10.0

#: Seconds between the looks of the watcher of a start (:func:`_start_held`) whether the start has ended.
_WATCH_INTERVAL = 0.02

#: Seconds the embedded cluster may take to close (0.05-0.8 s) before its worker processes are stopped.
CLOSE_TIMEOUT = 20.0

#: Dask settings of the embedded cluster (its workers run one long batch at a time, one per core):
#:
#: - ``MALLOC_TRIM_THRESHOLD_`` unset: distributed sets 65536 in its workers,
#:   which fixes glibc's mmap threshold, so that every block's multi-megabyte
#:   temporaries are mapped and unmapped anew (page faults): 1.15-1.35x slower per batch;
#: - no statistical profiler in the workers (it samples their threads every
#:   10 ms for the dashboard's profile page), the event-loop watchdog of the
#:   scheduler, nannies and workers every second instead of every 20 ms, and
#:   the system monitor (the dashboard's resource plots) every 5 s instead of
#:   0.5 s: together they took about 3 % of a busy core's time, which the
#:   batches lose when every core works (docs/benchmarks.md, session 9).
#:
#: A cluster given by ``scheduler`` or ``client`` keeps its own settings.
EMBEDDED_CLUSTER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                           "distributed.worker.profile.enabled": False,
                           "distributed.admin.tick.interval": "1s",
                           "distributed.admin.system-monitor.interval": "5s"}

_WORKER_SETUP = "wingwatch.campaign.worker_setup"


def default_workers() -> int:
    """One worker per core available to this process."""
    return available_cores()


def worker_start_method(start_method: str = "auto", n_workers: int | None = None) -> str:
    """The start method the embedded cluster uses for ``start_method`` (``auto`` resolved; see module docstring).

    Raises :class:`~wingwatch.errors.ScenarioError` for an unknown method or
    one this platform does not offer.
    """
    import multiprocessing

    if start_method not in START_METHODS:
        raise ScenarioError(f"start_method must be one of {', '.join(START_METHODS)}; got {start_method!r}")
    offered = multiprocessing.get_all_start_methods()
    if start_method == "auto":
        return "fork" if "fork" in offered and _fork_is_safe(n_workers or default_workers()) else "spawn"
    if start_method not in offered:
        raise ScenarioError(f"start_method {start_method!r} is not available on this platform "
                            f"(available: {', '.join(offered)})")
    return start_method


def _fork_is_safe(n_workers: int) -> bool:
    """Linux, no thread but the main one, and a small process (see module docstring)."""
    if not sys.platform.startswith("linux") or not _only_the_main_thread():
        return False
    import psutil

    share = machine_memory() / max(n_workers, 1)
    return psutil.Process().memory_info().rss < FORK_MEMORY_FRACTION * share


def machine_memory() -> int:
    """Bytes of memory this process may use (dask's reading: the machine's, or its cgroup's limit)."""
    from distributed.system import MEMORY_LIMIT

    return int(MEMORY_LIMIT)


def _only_the_main_thread(grace: float = 0.1) -> bool:
    """Whether this is the main thread and no other runs, those that are ending (a stopped progress bar's)
    having had ``grace`` seconds to end."""
    if threading.current_thread() is not threading.main_thread():
        return False
    deadline = time.monotonic() + grace
    for thread in threading.enumerate():
        if thread is threading.current_thread():
            continue
        try:
            thread.join(max(0.0, deadline - time.monotonic()))
        except (RuntimeError, AssertionError):  # a thread started outside Python cannot be joined
            return False
        if thread.is_alive():
            return False
    return True


def local_cluster(n_workers: int | None = None, start_method: str = "auto", *,
                  fork_timeout: float | None = None, spawn_timeout: float | None = None):
    """An embedded LocalCluster of single-threaded worker processes (``n_workers`` default: one per core).

    ``start_method``: how the workers start (:data:`START_METHODS`, module
    docstring); the method used is the cluster's attribute
    ``wingwatch_start_method``. Forked workers that are not all up within
    ``fork_timeout`` seconds (default :data:`FORK_START_TIMEOUT`; they take
    about 0.2 s) are taken for workers that inherited a lock held at the fork:
    the cluster is closed and started again with spawned workers, with a
    :class:`RuntimeWarning`. Spawned (or forkserver) workers not all up within
    ``spawn_timeout`` seconds (default :data:`SPAWN_START_TIMEOUT`; they take
    2-3 s here) raise :class:`~wingwatch.errors.ClusterError`: a worker whose
    interpreter cannot start (a broken environment, a hung import) would
    otherwise keep the campaign waiting for ever.
    """
    _refuse_in_a_starting_worker()
    n_workers = _worker_count(n_workers)
    method = worker_start_method(start_method, n_workers)
    if method == "fork":
        timeout = FORK_START_TIMEOUT if fork_timeout is None else fork_timeout
        try:
            return _started_cluster(n_workers, "fork", death_timeout=timeout)
        except Exception as exc:  # noqa: BLE001 - whatever kept the forked workers from starting
            warnings.warn(f"the forked campaign workers did not start within {timeout:g} s ({exc}); "
                          "spawning them instead", RuntimeWarning, stacklevel=caller_stacklevel())
            method = "spawn"
    timeout = SPAWN_START_TIMEOUT if spawn_timeout is None else spawn_timeout
    try:
        return _started_cluster(n_workers, method, death_timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - whatever kept the workers from starting, said in the message
        timed_out = isinstance(exc, (AssertionError, TimeoutError))  # dask's timeout: AssertionError: Status.starting
        reason = "a worker did not connect to the scheduler in time" if timed_out else f"{type(exc).__name__}: {exc}"
        raise ClusterError(f"the campaign's {n_workers} worker process(es) ({method}) did not all start"
                           f"{f' within {timeout:g} s' if timed_out else ''} ({reason}); check that `python -c "
                           f"'import wingwatch'` works in this environment{_main_module_advice()}") from exc


def _main_module_advice() -> str:
    """What to check when spawned workers did not start and this program runs a script: whether it guards its
    campaign by ``if __name__ == "__main__":`` (a spawned worker imports the script first, which started a campaign
    of its own: :func:`_refuse_in_a_starting_worker`)."""
    script = getattr(sys.modules.get("__main__"), "__file__", None)
    package = Path(__file__).resolve().parents[1]
    if script is None or Path(script).stem == "wingwatch" or package in Path(script).resolve().parents:
        return ""  # python -c, a notebook, or wingwatch's own command line
    return (f", and that {script} runs its campaign only under `if __name__ == \"__main__\":` (each spawned "
            "worker imports it first)")


def _refuse_in_a_starting_worker() -> None:
    """Refuse (ClusterError) to start a cluster in a spawned process that is still importing its parent's main
    module: a script that runs a campaign without ``if __name__ == "__main__":`` does so in each spawned worker,
    where multiprocessing's own error says nothing of the campaign."""
    import multiprocessing

    if getattr(multiprocessing.current_process(), "_inheriting", False):  # set by multiprocessing.spawn meanwhile
        raise ClusterError("this process is a campaign worker being started, and importing the main module of the "
                           "program that started it started a campaign again: run the campaign only under "
                           "`if __name__ == \"__main__\":` in your script")


def _worker_processes() -> set:
    """This process's child processes that are multiprocessing workers (not its resource tracker)."""
    import psutil

    found = set()
    for child in psutil.Process().children():
        try:
            if "resource_tracker" not in " ".join(child.cmdline()):
                found.add(child)
        except psutil.Error:  # ended meanwhile
            pass
    return found


def _started_since() -> Callable[[], set]:
    """A function that gives the worker processes of this process (:func:`_worker_processes`) started since."""
    before = _worker_processes()
    return lambda: _worker_processes() - before


def _terminate(processes: set) -> None:
    """Send ``processes`` SIGTERM, without waiting for them (nor reaping them: their parent, multiprocessing,
    does, and warns of a child's exit status read before it)."""
    import psutil

    for process in processes:
        try:
            process.terminate()
        except psutil.Error:
            pass


def _stop(processes: set, grace: float = 3.0) -> None:
    """Terminate ``processes``, then kill those still alive after ``grace`` seconds."""
    import psutil

    _terminate(processes)
    for process in psutil.wait_procs(list(processes), timeout=grace)[1]:
        try:
            process.kill()
        except psutil.Error:
            pass


def _worker_count(n_workers: int | None, names: dict[str, str] | None = None) -> int:
    """``n_workers`` of the embedded cluster, one per core when None; refused (ScenarioError) unless a whole number
    from 1 to the cores available (:func:`~wingwatch.machine.available_cores`), the messages naming the arguments
    by ``names`` (:data:`ARGUMENT_NAMES` by default, as :func:`check_connection`'s).

    Each worker runs one single-threaded batch at a time, so workers beyond
    the cores only share them; and dask starts every one before the first
    batch: 100000 of them waited minutes without a word. An existing cluster's
    size (``scheduler``, ``client``) is not checked: it is not this machine's.
    """
    if n_workers is None:
        return default_workers()
    names = ARGUMENT_NAMES if names is None else names
    workers = names["workers"]
    if isinstance(n_workers, bool) or not isinstance(n_workers, numbers.Integral):
        raise ScenarioError(f"{workers} must be a whole number of worker processes, got {n_workers!r}")
    if n_workers < 1:
        raise ScenarioError(f"{workers} must be >= 1, got {n_workers}")
    cores = available_cores()
    if n_workers > cores:
        given = f"{workers} {n_workers}" if workers.startswith("--") else f"{workers} = {n_workers}"
        raise ScenarioError(f"{given} is more than the {cores} core{'' if cores == 1 else 's'} this process may "
                            f"use: the local cluster runs one single-threaded worker per core; give at most {cores} "
                            f"(the default), or {names['scheduler']} for a larger cluster")
    return int(n_workers)


def _started_cluster(n_workers: int, method: str, death_timeout: float | None = None):
    """The LocalCluster, its workers started with ``method``; if it cannot start, the worker processes it left
    running are stopped (dask leaves one that never connected to the scheduler) and the error is raised.

    A Ctrl-C meanwhile is held until the start ends (:func:`_start_held`),
    then the cluster is closed (:func:`close_within`) and KeyboardInterrupt
    raised: one raised inside dask's start left a cluster half started,
    whose closing at exit failed with a traceback, and forked workers it
    reached before they ignore Ctrl-C printed theirs.
    """
    started = _started_since()
    with _start_held(started) as pressed:
        try:
            cluster = _cluster(n_workers, method, death_timeout)
        except BaseException as exc:  # an error (the workers stopped after a Ctrl-C among them), or a Ctrl-C
            _stop(started())
            if pressed() or isinstance(exc, KeyboardInterrupt):
                _forget_unstarted_clusters()
            if pressed():
                raise KeyboardInterrupt from None
            raise
    if pressed():
        close_within(cluster, started)
        raise KeyboardInterrupt
    return cluster


@contextmanager
def _start_held(started: Callable[[], set], grace: float = INTERRUPTED_START_GRACE
                ) -> Iterator[Callable[[], bool]]:
    """Hold every Ctrl-C while the block starts (part of) the embedded cluster; yields ``pressed()``.

    The first press gives the start ``grace`` seconds to end; then a
    watching thread stops the worker processes ``started()``, which makes it
    fail at once (a hung start would otherwise hold the Ctrl-C for up to
    :data:`SPAWN_START_TIMEOUT`). The watcher takes the presses that come
    while every other thread blocks SIGINT (:func:`_ctrl_c_blocked_in_new_threads`)
    itself, at once: Python's handler runs only in the main thread, which
    ran it only when dask's wait for the start returned to Python code, up
    to 10 s later. Forked workers inherit the handler that holds it, so a
    press before they ignore Ctrl-C (:mod:`~wingwatch.campaign.worker_setup`)
    stops none of them.
    """
    from wingwatch.interrupts import deferred_interrupt, holds_here

    presses: list[float] = []  # appended by the signal handler, which must not start a thread or take a lock
    ended = threading.Event()
    takes_presses = holds_here()  # else Ctrl-C is the program's own, or acts as without wingwatch: left alone

    def bound_the_start() -> None:
        next_press = _blocked_presses_taken() if takes_presses else None
        while not ended.is_set():
            if next_press is None:
                ended.wait(0.1)
            elif next_press(_WATCH_INTERVAL):
                presses.append(time.monotonic())
            if presses and time.monotonic() - presses[0] > grace:
                _terminate(started())  # the start fails at once; the block's end stops what is left
                return

    watch = threading.Thread(target=bound_the_start, name="wingwatch interrupted start", daemon=True)
    with deferred_interrupt(hold_every_press=True, on_press=lambda: presses.append(time.monotonic())) as pressed:
        watch.start()
        try:
            yield lambda: pressed() or bool(presses)
        finally:
            ended.set()
            watch.join()


def _blocked_presses_taken() -> Callable[[float], bool] | None:
    """In the calling thread: block SIGINT, and give ``press(timeout)``, which waits up to ``timeout`` seconds for
    a SIGINT that no thread takes (all block it) and takes it, saying whether one came; None where signal masks are
    not offered (Windows)."""
    import signal

    if not hasattr(signal, "sigtimedwait"):
        return None
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    return lambda timeout: signal.sigtimedwait({signal.SIGINT}, timeout) is not None


def close_within(cluster, started: Callable[[], set], timeout: float = CLOSE_TIMEOUT) -> None:
    """Close the embedded ``cluster`` within ``timeout`` seconds, Ctrl-C held meanwhile (then raised).

    dask's own close waits without a bound (``with cluster:``); one that
    does not end in time, or fails (a worker still starting), is given up:
    the worker processes ``started()`` are stopped and the cluster is
    dropped from dask's register (:func:`_forget_unstarted_clusters`), so
    that its exit hook does not try again. A worker its nanny kills as it does
    not close in time is not logged
    (:func:`~wingwatch.campaign.worker_setup.killed_workers_unlogged`).
    """
    from distributed.core import Status

    from wingwatch.campaign.worker_setup import killed_workers_unlogged
    from wingwatch.interrupts import held_interrupt

    with held_interrupt(), killed_workers_unlogged():
        try:
            cluster.close(timeout=timeout)
        except Exception:  # noqa: BLE001 - TimeoutError, or dask's assertion on a worker still starting
            pass
        if getattr(cluster, "status", Status.closed) != Status.closed:
            _stop(started())
            _forget_unstarted_clusters(cluster)


def _forget_unstarted_clusters(given=None) -> None:
    """Drop the clusters whose start was interrupted (and ``given``, one that did not close) from dask's register:
    its exit hook closes each cluster there, and one still starting fails an assertion (a traceback after the
    interruption's message)."""
    from distributed.core import Status
    from distributed.deploy.spec import SpecCluster

    register = getattr(SpecCluster, "_instances", None)  # dask's private register (distributed 2026.11.0)
    if register is None:  # a dask without it: its exit hook has nothing of ours to close
        return
    for cluster in list(register):
        if cluster is given or getattr(cluster, "status", Status.closed) in (Status.created, Status.init,
                                                                             Status.starting):
            register.discard(cluster)


def _cluster(n_workers: int, method: str, death_timeout: float | None):
    import dask
    from distributed import LocalCluster

    with dask.config.set({**EMBEDDED_CLUSTER_CONFIG, "distributed.worker.multiprocessing-method": method}), \
            warnings.catch_warnings():
        # Python >= 3.12 warns at every fork from a process with threads; the
        # threads here are the cluster's own (the caller's were checked above)
        warnings.filterwarnings("ignore", message=r".*use of fork\(\) may lead to deadlocks",
                                category=DeprecationWarning)
        # the dashboard on a free port: dask's fixed 8787 warns "already in use" for a second cluster; each
        # nanny gets a copy of these settings (its own refers to dask's, which the with block restores) to
        # start its worker again with them if it dies
        with _ctrl_c_blocked_in_new_threads():
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", env=dict(WORKER_ENVIRONMENT), preload=[_WORKER_SETUP],
                                   death_timeout=death_timeout, config=copy.deepcopy(dask.config.config))
    for nanny in cluster.workers.values():  # the bound is for the first start; restarts wait as dask's do
        nanny.death_timeout = None
    _without_gc_diagnosis()
    cluster.wingwatch_start_method = method
    return cluster


def _without_gc_diagnosis() -> None:
    """Undo the embedded scheduler's GC diagnosis in this process, the campaign's.

    Dask's scheduler hooks a callback into every full garbage collection of
    its process (``distributed.gc``: it reads the process's memory and logs
    what the collection freed, at debug level). A Ctrl-C that arrives while
    Python runs such a callback raises its KeyboardInterrupt there, where
    Python reports it as "Exception ignored in ... _gc_callback" and goes on:
    the campaign ignored the press and ran to its end. Without the callback
    the press stops the campaign wherever it comes. The scheduler's close
    asks for the same again, which then does nothing; another scheduler of
    this process keeps its own.
    """
    from distributed.gc import disable_gc_diagnosis

    disable_gc_diagnosis()


@contextmanager
def _ctrl_c_blocked_in_new_threads() -> Iterator[None]:
    """Block SIGINT in this thread while the block runs, so that the threads it starts (dask's event loop, the
    watchers that start the worker processes) block it for good, and so do the processes they start.

    A blocked signal stays blocked through ``exec``: a spawned worker is a
    new interpreter that imports Python's site, distributed and wingwatch
    (2-9 s) before its set-up ignores Ctrl-C
    (:func:`~wingwatch.campaign.worker_setup.dask_setup`); a Ctrl-C to the process group meanwhile
    printed each worker's KeyboardInterrupt traceback before the campaign's
    line. The campaign's process owns Ctrl-C: while every thread blocks it,
    the watcher of :func:`_start_held` takes a press at once (Python's
    handler would run only once this thread returns to Python code, which
    dask's wait for the start does every 10 s), and it closes the cluster.
    Where signal masks are not offered (Windows), nothing changes. multiprocessing's resource tracker is started first,
    here: starting it (at the first worker spawned) unblocks SIGINT in the
    thread that starts it, whatever its mask was (Python 3.11's
    ``resource_tracker.ensure_running``); later calls find it running.
    """
    import signal

    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


#: How :func:`check_connection` names its arguments by default: as :func:`~wingwatch.campaign.run_campaign`'s
#: keywords (the command line names them by its options, without a client).
ARGUMENT_NAMES = {"workers": "workers", "scheduler": "scheduler", "client": "client", "start_method": "start_method"}


def check_connection(workers: int | None, scheduler: str | None, client, start_method: str = "auto",
                     names: dict[str, str] = ARGUMENT_NAMES) -> None:
    """Refuse arguments :func:`connect` cannot use (ScenarioError), a malformed scheduler address among them
    (:func:`check_scheduler_address`), before anything is simulated or started.

    ``names`` says how the messages name the arguments: ``workers``,
    ``scheduler``, ``start_method`` and, where the caller takes one,
    ``client`` (``--workers``, ``--scheduler`` and ``--start-method`` on the
    command line, which takes no client).
    """
    if sum(x is not None for x in (scheduler, client)) > 1 or (workers is not None and scheduler is not None):
        choices = [f"{names['workers']} (local cluster)", f"{names['scheduler']} (address)"]
        raise ScenarioError(f"give {choices[0]} or {choices[1]}, not both: an existing cluster has its own workers"
                            if "client" not in names else
                            f"give at most one of {choices[0]}, {choices[1]} or {names['client']}")
    if start_method != "auto" and (scheduler is not None or client is not None):
        others = "a scheduler or client" if "client" in names else f"the cluster of {names['scheduler']}"
        raise ScenarioError(f"{names['start_method']} applies to the embedded cluster only, not to {others}")
    if start_method not in START_METHODS:
        raise ScenarioError(f"{names['start_method']} must be one of {', '.join(START_METHODS)}; got "
                            f"{start_method!r}")
    if scheduler is None and client is None:
        _worker_count(workers, names)
    if scheduler is not None:
        check_scheduler_address(scheduler)


def check_scheduler_address(address: str) -> None:
    """Refuse a scheduler address dask's client cannot connect to, as dask reads it, before anything is planned.

    ``host:port`` without a scheme is ``tcp://host:port``; the scheme must be
    one of dask's (``tcp``, ``tls``, ``ws``, ``wss``, ``ucx``, ``inproc``) and,
    but for ``inproc``, the location a host and a port in 1-65535. A
    ``tls://`` or ``wss://`` address needs the client's TLS credentials in
    dask's configuration. dask's client checks the same only once it is
    started, and a client whose start fails so is never closed: its
    ``__del__`` waited 40 s for a connection that could not be, then printed a
    traceback. Takes milliseconds; whether the scheduler answers is for
    :func:`connect` to find.

    Parameters
    ----------
    address : str
        The scheduler's address, e.g. ``tcp://10.0.0.5:8786``.

    Raises
    ------
    ScenarioError
        Naming the address, what is wrong with it and the form expected.
    """
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        registry.get_backend(scheme)
        port = None if scheme == "inproc" else parse_host_port(location)[1]
    except ValueError as exc:  # dask's parse of the address: no port, an unknown scheme, ...
        raise ScenarioError(f"{address!r} is not a Dask scheduler address ({exc}); expected tcp://host:port "
                            "(or host:port), e.g. tcp://10.0.0.5:8786") from None
    if port is not None and not 0 < port < 2**16:
        raise ScenarioError(f"{address!r} is not a Dask scheduler address (port {port} is not in 1-65535); "
                            "expected tcp://host:port (or host:port), e.g. tcp://10.0.0.5:8786")
    if scheme in ("tls", "wss"):
        _check_tls_credentials(address)


def _check_tls_credentials(address: str) -> None:
    """Refuse a TLS scheduler when dask's configuration gives the client no TLS credentials (ScenarioError)."""
    from distributed.security import Security

    if Security().get_connection_args("client").get("ssl_context") is None:
        raise ScenarioError(f"cannot connect to the Dask scheduler at {address}: a {address.split(':')[0]}:// "
                            "scheduler needs the client's TLS credentials in dask's configuration "
                            "(distributed.comm.tls.ca-file, distributed.comm.tls.client.cert and "
                            "distributed.comm.tls.client.key), which the campaign's client reads")


def _forget_unstarted_client(exc: BaseException) -> None:
    """Stop the event loop of the dask Client whose start raised ``exc``, so that its ``__del__`` has nothing to do.

    A Client whose constructor raises keeps its event loop running and its
    status "connecting": its ``__del__`` (at the latest when the process
    exits) then waits twice the connection timeout for a close that cannot
    happen, and prints ``Exception ignored in: <function Client.__del__
    ...>`` with a ``TimeoutError``. The half-made client is found in the
    frame of its constructor in ``exc``'s traceback; nothing is done when
    there is none (dask's constructor closed it itself).
    """
    from distributed import Client

    tb = exc.__traceback__
    while tb is not None:
        frame = tb.tb_frame
        if frame.f_code is Client.__init__.__code__ and isinstance(frame.f_locals.get("self"), Client):
            half_made = frame.f_locals["self"]
            half_made.status = "closed"  # what close(), called by __del__, checks first: this ends the hang
            # Stopping its event loop's thread needs dask's private LoopRunner (checked against distributed
            # 2026.11.0): the public close() stops it only for a client still "connecting", not for one dask marked
            # "closed" itself after a connection timed out (its thread then runs until the process exits). Without
            # the attribute (a constructor that failed before making it, or a dask that renamed it) the thread
            # just runs until exit: __del__ still returns at once. The hang is covered by
            # test_a_client_whose_start_raises_is_stopped_so_that_its_del_waits_for_nothing.
            try:
                half_made._loop_runner.stop()
            except AttributeError:
                pass
        tb = tb.tb_next


@contextmanager
def connect(workers: int | None, scheduler: str | None, client, start_method: str = "auto",
            before_fork: Callable[[], None] | None = None) -> Iterator[tuple[object, int, str | None]]:
    """A dask Client, the number of worker threads it offers, and the embedded cluster's start method.

    Exactly one of: ``client`` (used as it is), ``scheduler`` (an address to
    connect to), or neither (an embedded cluster of ``workers`` processes,
    started with ``start_method``). ``before_fork`` is called first when the
    embedded cluster forks its workers, so that they inherit what it loads.
    The start method is None on a cluster this call did not create.
    """
    from distributed import Client

    check_connection(workers, scheduler, client, start_method)
    if client is not None:
        yield client, _threads(client), None
        return
    if scheduler is not None:
        try:
            # the default client only while connected (as_current below): one that cannot connect is never
            # closed, and as the process's default it stayed the scheduler of every later dask computation
            remote = Client(scheduler, timeout="20s", set_as_default=False)
        except (ValueError, TypeError, OSError) as exc:  # the address is checked: mostly no scheduler answered
            _forget_unstarted_client(exc)
            raise ScenarioError(f"cannot {'reach' if isinstance(exc, OSError) else 'connect to'} the Dask scheduler "
                                f"at {scheduler}: {exc}") from None
        with remote, remote.as_current():
            yield remote, _threads(remote), None
        return
    workers = _worker_count(workers)
    method = worker_start_method(start_method, workers)
    if method == "fork" and before_fork is not None:
        before_fork()
        method = worker_start_method(start_method, workers)  # what it loaded may have started a thread
    from wingwatch.campaign.worker_setup import quiet_closing

    with quiet_closing() as quiet, _embedded_client(workers, method) as local:
        try:
            yield local, _threads(local), method
        finally:
            quiet_shutdown_of(local)
            quiet()  # this process's scheduler and client: what the close cancels, until the cluster is closed


@contextmanager
def _embedded_client(n_workers: int, method: str) -> Iterator[object]:
    """A Client of a new embedded cluster (:func:`local_cluster`), both started with a Ctrl-C held
    (:func:`_start_held`: KeyboardInterrupt once they are closed again) and closed within
    :data:`CLOSE_TIMEOUT` when the block ends (:func:`close_within`)."""
    from distributed import Client

    started = _started_since()
    cluster = local_cluster(n_workers, method)
    try:
        with _start_held(started, INTERRUPTED_CONNECT_GRACE) as pressed:
            local = Client(cluster)
        try:
            if pressed():
                raise KeyboardInterrupt
            yield local
        finally:
            try:
                local.close(timeout=CLOSE_TIMEOUT)
            except Exception:  # noqa: BLE001 - the cluster's close below ends what is left
                pass
    finally:
        close_within(cluster, started)


def quiet_shutdown_of(client) -> None:
    """Just before an embedded cluster closes: its workers drop dask's heartbeat traceback of the closing scheduler.

    Installed then, not when the workers start, so that a heartbeat failing
    while the campaign runs (a stalled scheduler) is still logged
    (:mod:`wingwatch.campaign.worker_setup`). A worker that cannot be
    reached any more is left alone.

    Parameters
    ----------
    client : distributed.Client
        The client of the embedded cluster about to close.
    """
    from wingwatch.campaign.worker_setup import quiet_shutdown

    try:
        client.run(quiet_shutdown, on_error="ignore")
    except Exception:  # noqa: BLE001 - closing anyway: the filter only spares a log record
        pass


def _threads(client) -> int:
    workers = client.scheduler_info(n_workers=-1)["workers"] if _takes_n_workers(client) else \
        client.scheduler_info()["workers"]
    return max(1, sum(w.get("nthreads", 1) for w in workers.values()))


def _takes_n_workers(client) -> bool:
    import inspect

    return "n_workers" in inspect.signature(client.scheduler_info).parameters
