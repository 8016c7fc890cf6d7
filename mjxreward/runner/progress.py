"""Progress output of a training run: a rich bar on a terminal, plain lines otherwise."""

from __future__ import annotations

import math
import sys
import time

class Progress:
    """Rich progress bar on a terminal; plain lines (one per evaluation) otherwise.

    Args:
      total_steps: env steps per seed at the end of the run.
      start_steps: env steps per seed already done (a resumed run).
      enabled: ``False`` prints nothing (``verbose=False``, or not process 0).

    >>> p = Progress(total_steps=1000, start_steps=0)
    >>> p.log("resumed")
    resumed
    """

    def __init__(self, total_steps: int, start_steps: int, enabled: bool = True):
        self.total, self.start = total_steps, start_steps
        self.t0 = time.perf_counter()
        self.enabled = enabled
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

    def _sps(self, steps):
        dt = time.perf_counter() - self.t0
        return (steps - self.start) / dt if dt > 0 else 0.0

    def update(self, steps: int, success: float | None = None, line: str | None = None):
        if not self.enabled:
            return
        sps = self._sps(steps)
        if self._bar is not None:
            kw = {"sps": f"{sps:,.0f}"}
            if success is not None:
                kw["success"] = f"{success:.2f}"
            self._bar.update(self._task, completed=steps, **kw)
            if line:
                self._bar.console.log(line)
        elif line:
            left = (self.total - steps) / sps if sps > 0 else float("nan")
            eta = f"{left:.0f}s" if math.isfinite(left) else "-"
            print(f"{line}  {sps:,.0f} steps/s  ETA {eta}", flush=True)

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
