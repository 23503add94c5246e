"""Progress lines for logs: ``progress: N/M frames`` at most once a second.

Render farm managers (Deadline, OpenCue, Tractor, ...) read a task's progress
from its log with a pattern; a terminal progress bar redraws one line with
carriage returns, which a log cannot show. :class:`ProgressLines` writes
whole lines instead::

    progress: 1/120 frames
    progress: 37/120 frames        (a second later)
    ...
    progress: 120/120 frames       (always, when the last frame is done)

The first frame and the last are always written; between them, at most one
line per ``interval`` seconds.
"""

from __future__ import annotations

import sys
import time

#: ``--progress`` choices: auto = a bar on a terminal, nothing otherwise
MODES = ("auto", "bar", "lines", "none")


class ProgressLines:
    """Count frames and write ``progress: N/M frames`` lines, throttled.

    Parameters
    ----------
    total : M, the frames to draw
    stream : where the lines go (stderr), flushed after each line
    interval : seconds between two lines (the first and the last excepted)
    clock : seconds, monotonic (``time.monotonic``)
    """

    def __init__(self, total: int, stream=None, interval: float = 1.0,
                 clock=time.monotonic):
        self.total, self.interval, self.clock = int(total), float(interval), clock
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self._last: float | None = None

    def update(self, n: int = 1) -> None:
        """``n`` more frames are done."""
        self.done += n
        now = self.clock()
        if self.done >= self.total or self._last is None or now - self._last >= self.interval:
            self.stream.write(f"progress: {self.done}/{self.total} frames\n")
            self.stream.flush()
            self._last = now
