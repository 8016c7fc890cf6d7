"""Progress output of a training run: a rich bar on a terminal, plain lines otherwise."""

from __future__ import annotations

import math
import statistics
import sys
import time

#: The recent intervals between printed lines whose median rate gives the ETA.
RECENT = 5


class Progress:
    """Rich progress bar on a terminal; plain lines (one per evaluation) otherwise.

    Each line gives the rate of the interval since the previous line and an ETA from the
    median rate of the last :data:`RECENT` intervals, so a pause (SIGSTOP) or a slow
    stretch, one interval among several, does not skew it for the rest of the run.

    Args:
      total_steps: env steps per seed at the end of the run.
      start_steps: env steps per seed already done (a resumed run).
      enabled: ``False`` prints nothing (``verbose=False``, or not process 0).
      clock: seconds, monotonic (``time.perf_counter``; a test gives its own).

    >>> t = iter([0.0, 0.5, 1.0, 2.0, 102.0, 103.0])  # the fourth interval held a 99-s pause
    >>> p = Progress(total_steps=1000, start_steps=0, clock=lambda: next(t))
    >>> for steps in (0, 50, 200, 300, 400):
    ...     p.update(steps, line=f"at {steps}")
    at 0  - steps/s  ETA -
    at 50  100 steps/s  ETA 10s
    at 200  150 steps/s  ETA 6s
    at 300  1 steps/s  ETA 7s
    at 400  100 steps/s  ETA 6s
    """

    def __init__(self, total_steps: int, start_steps: int, enabled: bool = True,
                 clock=time.perf_counter):
        self.total, self.start = total_steps, start_steps
        self.clock = clock
        self.enabled = enabled
        self._mark_at = (clock() if enabled else 0.0, start_steps)  # (time, steps) of the last line
        self._rates: list[float] = []  # steps/s of each interval between lines
        self._bar = None
        if enabled and sys.stdout.isatty():
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            self._bar = Progress(
                TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(),
                TextColumn("steps  success {task.fields[success]}"),
                TextColumn("{task.fields[sps]} steps/s"), TimeElapsedColumn(),
                TextColumn("ETA"), TimeRemainingColumn(),
            )
            self._bar.start()
            self._task = self._bar.add_task("train", total=total_steps, completed=start_steps,
                                            success="-", sps="-")

    def _mark(self, steps: int) -> float | None:
        """Closes the interval since the last mark at ``steps``: its rate (steps/s), or
        ``None`` when it trained no steps (an evaluation before the first iteration)."""
        now = self.clock()
        t, s = self._mark_at
        self._mark_at = (now, steps)
        if steps <= s or now <= t:
            return None
        self._rates.append((steps - s) / (now - t))
        return self._rates[-1]

    def update(self, steps: int, success: float | None = None, line: str | None = None):
        if not self.enabled:
            return
        if self._bar is not None:
            kw = {}
            if line:  # the bar's own column times the remaining steps; the rate is per line
                sps = self._mark(steps)
                kw["sps"] = "-" if sps is None else f"{sps:,.0f}"
            if success is not None:
                kw["success"] = f"{success:.2f}"
            self._bar.update(self._task, completed=steps, **kw)
            if line:
                self._bar.console.log(line)
        elif line:
            sps = self._mark(steps)
            typical = statistics.median(self._rates[-RECENT:]) if self._rates else 0.0
            left = (self.total - steps) / typical if typical > 0 else float("nan")
            eta = f"{left:.0f}s" if math.isfinite(left) else "-"
            rate = "-" if sps is None else f"{sps:,.0f}"
            print(f"{line}  {rate} steps/s  ETA {eta}", flush=True)

    def log(self, line: str):
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.console.log(line)
        else:
            print(line, flush=True)

    def close(self):
        if self._bar is not None:
            self._bar.stop()
