"""The suite's machine lock (``tests.helpers.share_machine`` / ``machine_alone``): a test that
loads the machine gets it in its turn, however busily the other workers' tests keep sharing it.
(``flock`` alone prefers no one: such a test once waited 100 s of a 370 s run, its worker idle.)"""

from __future__ import annotations

import fcntl
import multiprocessing as mp
import time
from pathlib import Path

from tests import helpers


def _busy_worker(base: str, offset_s: float, stop_at: float, sharing, stop) -> None:
    """Test after test, each holding the machine shared for 0.2 s, back to back."""
    with helpers.open_machine_locks(Path(base)) as locks:
        time.sleep(offset_s)
        while time.monotonic() < stop_at and not stop.is_set():
            helpers.share_machine(locks)
            sharing.set()
            time.sleep(0.2)
            fcntl.flock(locks[0], fcntl.LOCK_UN)


def test_a_test_that_loads_the_machine_gets_it_while_others_keep_sharing_it(tmp_path):
    ctx = mp.get_context("spawn")
    stop_at, stop = time.monotonic() + 10.0, ctx.Event()
    # two workers whose tests overlap: at every instant one of them holds the machine
    sharing = [ctx.Event(), ctx.Event()]
    workers = [
        ctx.Process(target=_busy_worker, args=(str(tmp_path), o, stop_at, e, stop))
        for o, e in zip((0.0, 0.1), sharing, strict=True)
    ]
    for w in workers:
        w.start()
    try:
        with helpers.open_machine_locks(tmp_path) as locks:
            assert all(e.wait(5.0) for e in sharing), "the busy workers never shared the machine"
            time.sleep(0.3)  # (both, back to back)
            helpers.share_machine(locks)  # our own test's share
            helpers.MACHINE_LOCK[0] = locks
            asked = time.monotonic()
            with helpers.machine_alone():
                waited = time.monotonic() - asked
            assert all(w.is_alive() for w in workers), "the busy workers stopped before the test"
            assert waited < 2.0, f"waited {waited:.1f} s for the machine"
    finally:
        helpers.MACHINE_LOCK[0] = None
        stop.set()
        for w in workers:
            w.join(timeout=15)
