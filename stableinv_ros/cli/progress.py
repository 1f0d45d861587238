"""A progress line on stderr for anything that takes more than a second."""
from __future__ import annotations

import sys
import time


class Progress:
    """Callable ``progress(stage, fraction)``; silent during the first ``delay`` seconds."""

    def __init__(self, label: str, delay: float = 1.0, stream=None):
        self.label, self.delay = label, delay
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.shown = False

    def __call__(self, stage: str, fraction: float):
        elapsed = time.perf_counter() - self.t0
        if elapsed < self.delay:
            return
        self.shown = True
        bar = '#' * int(20 * min(max(fraction, 0.0), 1.0))
        self.stream.write(f'\r{self.label}: {stage:<10s} [{bar:<20s}] {elapsed:6.1f} s')
        self.stream.flush()

    def close(self):
        if self.shown:
            self.stream.write('\n')
            self.stream.flush()
