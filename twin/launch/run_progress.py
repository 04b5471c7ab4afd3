"""A run's progress on stderr: a bar on a terminal (tqdm), a plain line every 10 % in a pipe.

Used by ``swarm-twin run`` and ``swarm-twin world`` (twin.launch.commands).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable


def run_progress(quiet: bool) -> Callable[[float, float], None] | None:
    """A run's progress: a bar on a terminal (tqdm), a plain line every 10 % in a pipe. The
    pace is measured from the first report (the run's first simulated second), so the wait
    for agents to start does not read as a crawl."""
    if quiet:
        return None
    first: list[float] = []  # the first report: simulated time, wall time

    def pace(t: float) -> float:
        now = time.monotonic()
        if not first:
            first.extend((t, now))
        return (t - first[0]) / (now - first[1]) if now > first[1] else 0.0

    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = None

        def show_bar(t: float, duration: float) -> None:
            nonlocal bar
            if bar is None:
                bar = tqdm(
                    total=round(duration, 1),
                    unit=" sim s",
                    file=sys.stderr,
                    dynamic_ncols=True,
                    bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} "
                    "sim s [{elapsed}<{remaining}{postfix}]",
                )
            bar.set_postfix_str(f"{pace(t):.1f}x real time", refresh=False)
            bar.update(round(t, 1) - bar.n)
            if t >= duration:
                bar.close()

        return show_bar
    last = [-1]

    def show(t: float, duration: float) -> None:
        pct = int(100 * t / duration)
        if pct // 10 == last[0] // 10:
            return
        last[0] = pct
        rate = pace(t)
        speed = (
            f"{rate:6.1f}x real time  ETA {(duration - t) / rate:5.0f} s" if rate > 0 else "started"
        )
        sys.stderr.write(f"  t = {t:7.1f} / {duration:.0f} s  {pct:3d}%  {speed}\n")
        sys.stderr.flush()

    return show
