"""A small text progress bar for long runs (shown only once a run takes more than a second)."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """Call with ``(k, n)`` each step; draws to ``stream`` at most every ``interval`` seconds.

    Nothing is drawn for runs that finish within ``delay`` seconds.
    """

    def __init__(self, label: str = "", stream=None, delay: float = 1.0, interval: float = 0.25, width: int = 30):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay = delay
        self.interval = interval
        self.width = width
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.drawn = False
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.next_pct = 10
        self.open = False  # a terminal line drawn without its newline yet

    def __call__(self, k: int, n: int):
        now = time.perf_counter()
        el = now - self.t0
        done = k >= n
        if el < self.delay or (not done and now - self.last < self.interval):
            return
        frac = k / n if n else 1.0
        if not self.tty:  # logs: one line per 10 %
            if 100 * frac + 1e-9 < self.next_pct and not done:
                return
            self.next_pct = int(100 * frac) // 10 * 10 + 10
        self.last = now
        fill = int(round(self.width * frac))
        eta = el * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * fill + "-" * (self.width - fill)
        lead = "\r" if self.tty else ""
        self.stream.write(f"{lead}{self.label} [{bar}] {100 * frac:5.1f}%  {el:6.1f} s elapsed, {eta:6.1f} s left")
        if done or not self.tty:
            self.stream.write("\n")
        self.open = self.tty and not done
        self.stream.flush()
        self.drawn = True

    def close(self):
        """End the bar's line (a run that stops early, is interrupted or fails leaves it open)."""
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False
