"""SIGINT / SIGTERM during training: noted, so the loop checkpoints and returns cleanly."""

from __future__ import annotations

import signal
import threading


class SignalGuard:
    """A context manager that turns SIGINT and SIGTERM into a flag while it is open.

    Handlers are installed only from the main thread (Python allows no other) and only
    when ``enabled``; the previous handlers come back on exit.

    >>> import os, signal
    >>> with SignalGuard() as guard:
    ...     os.kill(os.getpid(), signal.SIGTERM)
    ...     guard.name
    'SIGTERM'
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.received: int | None = None
        self._old: dict = {}

    def _note(self, signum, frame):  # noqa: ARG002
        self.received = signum

    def __enter__(self) -> "SignalGuard":
        if self.enabled and threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._note)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()

    @property
    def name(self) -> str | None:
        """The name of the signal received (``"SIGTERM"``), or ``None``."""
        return None if self.received is None else signal.Signals(self.received).name
