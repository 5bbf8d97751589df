"""Progress display of a sweep: tqdm when installed, else one self-overwriting line."""

from __future__ import annotations

import sys
from typing import TextIO


class Progress:
    """Counts of points done, failed and remaining.

    Parameters
    ----------
    total : int
        Points to solve in this run (already-done points excluded).
    enabled : bool
        False: count silently.
    stream : text stream
        Default ``sys.stderr``.
    """

    def __init__(self, total: int, enabled: bool = True, stream: TextIO | None = None):
        self.total = total
        self.done = 0
        self.failed = 0
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self._bar = None
        if enabled:
            try:
                from tqdm import tqdm
            except ImportError:
                self._bar = None
            else:
                self._bar = tqdm(total=total, unit="point", file=self.stream)

    @property
    def remaining(self) -> int:
        return self.total - self.done

    def text(self) -> str:
        return f"sweep: {self.done}/{self.total} done, {self.failed} failed, " \
               f"{self.remaining} remaining"

    def update(self, failed: bool) -> None:
        """Count one finished point (``failed``: not converged or errored)."""
        self.done += 1
        self.failed += int(failed)
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix(failed=self.failed, remaining=self.remaining)
            self._bar.update(1)
        elif getattr(self.stream, "isatty", lambda: False)():
            end = "\n" if self.remaining == 0 else ""
            print("\r" + self.text(), end=end, file=self.stream, flush=True)
        else:  # a log file: one line per point
            print(self.text(), file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
