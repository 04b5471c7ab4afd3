"""A campaign's local worker processes, and how far their runs got while they run.

Runs go to spawned processes (``concurrent.futures``); each run reports its simulated time to
the campaign over a queue every ``REPORT_EVERY_S`` (it only reads the world's clock, so results
are those of a run without it), and the campaign prints the runs still going: one 50-robot
hour takes many minutes, and a campaign silent for that long looks hung.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import signal
import time
from typing import Any

from twin.experiments.progress import Progress
from twin.protocol.config import RunConfig

#: How often (wall seconds) a run in a local worker says how far it got, and how often a
#: campaign in a log or a pipe prints the runs still going (a 50-robot hour takes minutes).
REPORT_EVERY_S = 5.0
RUNNING_EVERY_S = 60.0

#: In a local worker process: where its runs report their simulated time (``_init_worker``).
REPORTS: Any = None


def reporter(reports: Any, digest: str):
    """A run's progress hook: ``(digest, t, duration)`` onto ``reports`` every
    ``REPORT_EVERY_S``; it only reads the clock, so the run's results do not depend on it."""
    last = [-REPORT_EVERY_S]

    def report(t: float, duration: float) -> None:
        now = time.monotonic()
        if now - last[0] >= REPORT_EVERY_S:
            last[0] = now
            try:
                reports.put_nowait((digest, t, duration))
            except Exception:  # a full or closed queue: progress is not worth a run
                pass

    return report


def _ignore_sigint() -> None:
    # Ctrl-C is the campaign's to handle: a worker must not turn it into a failed run.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _init_worker(reports: Any, every_s: float) -> None:
    global REPORTS, REPORT_EVERY_S
    _ignore_sigint()
    REPORTS, REPORT_EVERY_S = reports, every_s


def local_pool(workers: int) -> tuple[cf.ProcessPoolExecutor, Any]:
    """``workers`` spawned processes and the queue their runs report progress on."""
    ctx = multiprocessing.get_context("spawn")
    reports = ctx.Queue()
    pool = cf.ProcessPoolExecutor(
        max_workers=workers,
        initializer=_init_worker,
        initargs=(reports, REPORT_EVERY_S),
        mp_context=ctx,
    )
    return pool, reports


def _label(config: RunConfig) -> str:
    pfddr = "PFDDR" if config.pfddr else "no PFDDR"
    return f"{config.robots} robots {config.scenario} {pfddr} seed {config.seed}"


def completed(futures: dict, reports: Any, progress: Progress, configs: dict):
    """The futures as they finish; meanwhile, with a local pool's ``reports``, the runs still
    going say how far they got (``Progress.running``)."""
    if reports is None:
        yield from cf.as_completed(futures)
        return
    left, where = set(futures), {}
    while left:
        done, left = cf.wait(left, timeout=REPORT_EVERY_S, return_when=cf.FIRST_COMPLETED)
        yield from done
        going = {futures[f] for f in left}
        while True:
            try:
                digest, t, duration = reports.get_nowait()
            except Exception:  # empty (or a queue left broken by a killed worker)
                break
            if digest in going:
                where[digest] = (t, duration)
        where = {d: v for d, v in where.items() if d in going}
        progress.running(
            [f"{_label(configs[d])} {t:.0f}/{dur:.0f} s" for d, (t, dur) in sorted(where.items())]
        )
