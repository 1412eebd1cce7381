"""Holding Ctrl-C (SIGINT) until a step that must not be cut short is done.

A KeyboardInterrupt raised inside xarray's netCDF write (between two of its
lock operations) leaves the file's lock taken, and the write's own clean-up
then waits for it for ever: a campaign interrupted while it wrote a point's
set-up hung without a word until a second Ctrl-C. Such steps hold the
interrupt (:func:`held_interrupt`) and stop once they are done.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Callable, Iterator

__all__ = ["NOT_STARTED", "deferred_interrupt", "held_interrupt", "holds_here"]

#: What a Ctrl-C before any command began says after ``interrupted``: during the import of the command line
#: (:func:`wingwatch.__main__.main`) or its parsing of the arguments (:func:`wingwatch.cli._usage_errors`).
NOT_STARTED = " before the command started: nothing was written"


@contextlib.contextmanager
def deferred_interrupt(hold_every_press: bool = False, on_press: Callable[[], None] | None = None
                       ) -> Iterator[Callable[[], bool]]:
    """Defer a first Ctrl-C (SIGINT) to the end of the current block; yields ``interrupted()``.

    The simulation loop asks ``interrupted()`` between blocks, where the
    records, events and supervisors agree, and stops there with its partial
    results. A second Ctrl-C interrupts at once (the previous handler is back),
    unless ``hold_every_press``: a campaign writing a batch holds them all,
    since a KeyboardInterrupt inside xarray's netCDF write leaves its file lock
    taken and closing the file then waits for it forever. Only Python's own
    handler, in the main thread, is replaced: elsewhere (a campaign's worker
    threads, a program with its own handler), Ctrl-C acts as it would without
    wingwatch and ``interrupted()`` stays False. ``on_press()``, if given, is
    called at each press held (in the signal handler: briefly), e.g. to bound
    the wait for a step that may not end by itself.
    """
    pressed = []
    if not holds_here():
        yield lambda: False
        return

    def defer(signum, frame):
        pressed.append(signum)
        if on_press is not None:
            on_press()
        if not hold_every_press:
            signal.signal(signal.SIGINT, signal.default_int_handler)

    signal.signal(signal.SIGINT, defer)
    try:
        yield lambda: bool(pressed)
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def holds_here() -> bool:
    """Whether :func:`deferred_interrupt` would hold a Ctrl-C here: in the main thread, with Python's own SIGINT
    handler installed (elsewhere it replaces no handler, and Ctrl-C acts as it would without wingwatch)."""
    return threading.current_thread() is threading.main_thread() and \
        signal.getsignal(signal.SIGINT) is signal.default_int_handler


@contextlib.contextmanager
def held_interrupt() -> Iterator[None]:
    """Hold every Ctrl-C (SIGINT) until the block ends, then raise KeyboardInterrupt if one came.

    For a step that must be complete or not begun: a file written (and
    counted as kept), whose write a KeyboardInterrupt would leave waiting on
    its lock. An error of the block propagates as it is. Where
    :func:`deferred_interrupt` replaces no handler (another thread, a
    program with its own handler), Ctrl-C acts as it would without it.
    """
    with deferred_interrupt(hold_every_press=True) as interrupted:
        yield
    if interrupted():
        raise KeyboardInterrupt
