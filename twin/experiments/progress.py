"""Progress of long work: a bar on a terminal (tqdm), plain lines in a pipe or a log file.

A log of a campaign read later, or a CI log, must not be full of carriage returns; a person at a
terminal wants one line that moves. Whoever reports progress says what is done; this module
decides how it shows.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _is_tty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # a closed or odd stream: no terminal
        return False


class Progress:
    """Work items done out of ``total``, with failures, elapsed time and an ETA.

    On a terminal: a tqdm bar. Elsewhere: one plain line per ``every`` items done (and the
    last), each complete, e.g. ``  12/390 runs  failed 0  elapsed 139 s  ETA 4376 s``, and
    for work whose items take minutes, what is still going (:meth:`running`), e.g.
    ``  running: 50 robots combined PFDDR seed 7 1260/3600 s``.
    """

    def __init__(
        self,
        total: int,
        already: int = 0,
        *,
        unit: str = "runs",
        stream: TextIO | None = None,
        every: int = 1,
        running_every_s: float = 60.0,
    ):
        self.total, self.done, self.failed = total, already, 0
        self.base, self.unit, self.every = already, unit, max(1, every)
        self.stream = stream if stream is not None else sys.stderr
        self.start = time.monotonic()
        self.running_every_s = running_every_s
        self._running_at = self.start  # (the first such line a minute in, not at once)
        self._bar = None
        if _is_tty(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(
                total=total,
                initial=already,
                unit=f" {unit}",
                file=self.stream,
                dynamic_ncols=True,
                smoothing=0.1,
                leave=True,
            )
            self._bar.set_postfix_str("failed 0")

    def note(self, text: str) -> None:
        """A line of its own (a retry, a failure), above the bar on a terminal."""
        if self._bar is not None:
            self._bar.write(f"  {text}", file=self.stream)
        else:
            self.stream.write(f"  {text}\n")
            self.stream.flush()

    def running(self, items: list[str]) -> None:
        """The runs still going and how far each got (``items``, already worded): on a
        terminal beside the bar; elsewhere a line of its own at most every ``running_every_s``."""
        if self._bar is not None:
            tail = f" | {'; '.join(items)}" if items else ""
            self._bar.set_postfix_str(f"failed {self.failed}{tail}")
            return
        now = time.monotonic()
        if not items or now - self._running_at < self.running_every_s:
            return
        self._running_at = now
        self.stream.write(f"  running: {'; '.join(items)}\n")
        self.stream.flush()

    def eta_s(self) -> float:
        elapsed = time.monotonic() - self.start
        rate = (self.done - self.base) / elapsed if elapsed > 0 else 0.0
        return (self.total - self.done) / rate if rate > 0 else 0.0

    def update(self, ok: bool = True) -> None:
        self.done += 1
        self.failed += not ok
        if self._bar is not None:
            if not ok:
                self._bar.set_postfix_str(f"failed {self.failed}", refresh=False)
            self._bar.update(1)
            if self.done >= self.total:
                self._bar.close()
            return
        if (self.done - self.base) % self.every and self.done < self.total:
            return
        elapsed = time.monotonic() - self.start
        self.stream.write(
            f"  {self.done}/{self.total} {self.unit}  failed {self.failed}  "
            f"elapsed {elapsed:.0f} s  ETA {self.eta_s():.0f} s\n"
        )
        self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
