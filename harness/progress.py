"""Progress of a long batch of runs: a live one-line bar on a terminal, plain periodic lines otherwise.

    bar = Progress(total=200, done=already, stream=sys.stderr)
    bar.update(landed=True)     # one more run finished
    bar.close()

The rate and ETA count only the runs finished by this process (a resumed campaign's earlier runs
are in ``done`` but not in the rate).
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

REDRAW = 0.2      # s between redraws of the bar
PLAIN_EVERY = 10.0  # s between plain lines


def _duration(s: float) -> str:
    if s != s or s == float("inf"):
        return "--"
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    def __init__(self, total: int, *, done: int = 0, landed: int = 0, label: str = "",
                 stream: TextIO | None = None, live: bool | None = None,
                 clock: Callable[[], float] = time.monotonic, every: float | None = None):
        self.total, self.done, self.landed, self.label = total, done, landed, label
        self.stream = sys.stderr if stream is None else stream
        self.live = self.stream.isatty() if live is None else live
        self.clock = clock
        self.every = (REDRAW if self.live else PLAIN_EVERY) if every is None else every
        self._start = clock()
        self._start_done = done
        self._last = -float("inf")

    def rate(self) -> float:
        dt = self.clock() - self._start
        n = self.done - self._start_done
        return n / dt if dt > 0 and n > 0 else 0.0

    def line(self) -> str:
        rate = self.rate()
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        frac = self.done / self.total if self.total else 1.0
        head = f"{self.label}: " if self.label else ""
        return (f"{head}{self.done}/{self.total} runs ({100 * frac:.0f} %), {rate:.2f} runs/s, "
                f"ETA {_duration(eta)}, landed {self.landed}/{self.done}")

    def update(self, landed: bool = False, n: int = 1) -> None:
        self.done += n
        self.landed += int(landed) * n
        now = self.clock()
        if now - self._last >= self.every or self.done >= self.total:
            self._last = now
            self._draw()

    def _draw(self) -> None:
        if self.live:
            width = 24
            filled = int(width * self.done / self.total) if self.total else width
            self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.line()}\x1b[K")
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.live:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()
