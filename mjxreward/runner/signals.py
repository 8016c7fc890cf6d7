"""SIGINT / SIGTERM during training: noted, so the loop checkpoints and returns cleanly.

A process that trains several runs one after another on someone else's behalf (an
experiment's cell worker) calls :func:`defer_stop_signals` once: a signal that arrives
while no guard is open (during set-up or compilation, or between two runs) is then kept,
the next :class:`SignalGuard` starts with it already received, and
:func:`stop_requested` reports it, so the process stops at its next checkpoint instead of
dying mid-write or training a whole run it was asked not to.
"""

from __future__ import annotations

import signal
import threading
from typing import Callable

SIGNALS = (signal.SIGINT, signal.SIGTERM)

# The process-wide stop request of :func:`defer_stop_signals`: whether it is in force, and
# the signal received since (``None``: none).
_deferred: dict = {"on": False, "signum": None}


def _keep(signum, frame):  # noqa: ARG001
    _deferred["signum"] = signum


def defer_stop_signals() -> Callable[[], None]:
    """Keeps SIGINT/SIGTERM as a stop request for the rest of this process's life.

    From now on a stop signal never kills the process outright: outside a guard it is
    noted (:func:`stop_requested`), and every later :class:`SignalGuard` opens with it.
    Python lets only the main thread install handlers; from another thread this does
    nothing.

    Returns:
      A function that restores the previous handlers and forgets the request.

    >>> import os, signal
    >>> undo = defer_stop_signals()
    >>> os.kill(os.getpid(), signal.SIGTERM)  # arrives while no guard is open
    >>> stop_requested()
    'SIGTERM'
    >>> with SignalGuard() as guard:  # the next run stops at its first checkpoint
    ...     guard.name
    'SIGTERM'
    >>> undo(); stop_requested() is None
    True
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    old = {sig: signal.signal(sig, _keep) for sig in SIGNALS}
    _deferred.update(on=True, signum=None)

    def undo() -> None:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        _deferred.update(on=False, signum=None)

    return undo


def stop_requested() -> str | None:
    """The name of the stop signal this process was sent since :func:`defer_stop_signals`
    (``"SIGTERM"``), or ``None`` (none yet, or not deferring)."""
    signum = _deferred["signum"]
    return None if signum is None else signal.Signals(signum).name


class SignalGuard:
    """A context manager that turns SIGINT and SIGTERM into a flag while it is open.

    Handlers are installed only from the main thread (Python allows no other) and only
    when ``enabled``; the previous handlers come back on exit. Under
    :func:`defer_stop_signals` a signal received earlier counts as received at entry, and
    one received inside also stays a request of the whole process.

    >>> import os, signal
    >>> with SignalGuard() as guard:
    ...     os.kill(os.getpid(), signal.SIGTERM)
    ...     guard.name
    'SIGTERM'
    """

    SIGNALS = SIGNALS

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.received: int | None = None
        self._old: dict = {}

    def _note(self, signum, frame):  # noqa: ARG002
        self.received = signum
        if _deferred["on"]:
            _deferred["signum"] = signum

    def __enter__(self) -> "SignalGuard":
        if self.enabled and threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._note)
            if _deferred["signum"] is not None:
                self.received = _deferred["signum"]
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()

    @property
    def name(self) -> str | None:
        """The name of the signal received (``"SIGTERM"``), or ``None``."""
        return None if self.received is None else signal.Signals(self.received).name
