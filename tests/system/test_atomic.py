"""Nothing lost: a writer SIGKILLed at random moments leaves the previous complete file or none,
never a part of one (twin.experiments.files: temporary file, fsync, rename).

The writer is a real process killed with SIGKILL (no clean-up code runs), at random points of
its loop, many times over; after each kill every target file is checked byte for byte against
the versions the writer can have written.
"""

from __future__ import annotations

import csv
import io
import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from twin.experiments import plan as C
from twin.experiments import runs as R
from twin.experiments.files import dumps_result

ROOT = Path(__file__).resolve().parents[2]

# Version i of the results file: a pure function of i, so any complete file can be recognised.
# Sizes vary from 100 kB to 2 MB, cheap to encode: most of a write's time is the write and the
# fsync, where a kill must not leave a part.
VERSION = """
def version(i):
    n = 12_500 + (i * 7919) % 250_000
    return {"version": i, "ticks": n, "blob": f"{i:08d}" * n, "rows": [[i, k] for k in range(50)]}
"""

WRITER = (
    VERSION
    + """
import json, sys
from pathlib import Path
from twin.experiments.files import write_result
target = Path(sys.argv[1])
i = json.loads(target.read_text())["version"] + 1 if target.exists() else 0
print("ready", flush=True)
while True:
    write_result(target, version(i))
    i += 1
"""
)


def _version(i: int) -> dict:
    scope: dict = {}
    exec(VERSION, scope)
    return scope["version"](i)


def _spawn(code: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        process_group=0,
    )


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the writer and any worker it started
    except ProcessLookupError:
        pass
    proc.wait()
    if proc.stdout:
        proc.stdout.close()


def test_results_file_survives_sigkill_at_random_points(tmp_path):
    target = tmp_path / "result.json"
    rng = random.Random(11)
    kills = 60
    partial = 0
    mid_write = 0  # kills that cut a write short (they leave its temporary file)
    versions_seen: set[int] = set()
    for _ in range(kills):
        temps_before = len(list(tmp_path.glob(".result.json.*.tmp")))
        proc = _spawn(WRITER, str(target))
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(rng.uniform(0.0, 0.25))
        _kill_group(proc)
        mid_write += len(list(tmp_path.glob(".result.json.*.tmp"))) - temps_before
        if not target.exists():
            continue  # killed before its first write: none is a valid outcome
        data = target.read_bytes()
        try:
            v = json.loads(data)["version"]
        except (ValueError, KeyError):
            partial += 1
            continue
        if data != dumps_result(_version(v)):
            partial += 1
        versions_seen.add(v)
    print(
        f"{kills} kills ({mid_write} in the middle of a write), {len(versions_seen)} versions "
        f"seen; partial files found: {partial}"
    )
    assert partial == 0
    assert len(versions_seen) > kills // 2  # the writer did get to write between kills
    assert mid_write >= 5  # and the kills did land inside writes
    # a leftover temp file (a kill between create and rename) is never mistaken for a result
    assert all(
        p.name.startswith(".") and p.suffix == ".tmp" for p in tmp_path.iterdir() if p != target
    )


CAMPAIGN = """
name = "kill-me"
replicates = 16
seed = 9
[base]
robots = 2
duration = 4.0
[grid]
scenario = ["ideal", "motor", "sensor"]
faulty = [1]
"""

CAMPAIGN_RUNNER = textwrap.dedent("""
    import concurrent.futures as cf, sys
    from twin.experiments import plan as C
    from twin.experiments import runs as R
    # imported before "ready": the kills land among the runs, not the imports
    import twin.experiments.lockstep
    camp = C.load(open(sys.argv[1]).read())
    print("ready", flush=True)
    with cf.ThreadPoolExecutor(1) as pool:
        R.run_campaign(camp, sys.argv[2], executor=pool)
    print("done", flush=True)
""")


def _check_store(out: Path, expected: dict[str, bytes]) -> int:
    """Partial files in a campaign directory: stored runs, campaign.json, runs.csv."""
    partial = 0
    for f in (out / "runs").glob("*.json"):
        want = expected.get(f.stem)
        if want is None or f.read_bytes() != want:
            partial += 1
    for name in ("campaign.json",):
        f = out / name
        if f.exists():
            try:
                meta = json.loads(f.read_text())
                assert meta["name"] == "kill-me" and isinstance(meta["sessions"], list)
            except (ValueError, KeyError, AssertionError):
                partial += 1
    f = out / "runs.csv"
    if f.exists():
        rows = list(csv.reader(io.StringIO(f.read_text())))
        if len(rows) != 1 + len(expected) or any(len(r) != len(rows[0]) for r in rows):
            partial += 1
    return partial


def test_campaign_killed_at_random_points_resumes_with_complete_runs(tmp_path):
    from twin.experiments.lockstep import run_direct

    spec = tmp_path / "camp.toml"
    spec.write_text(CAMPAIGN)
    out = tmp_path / "out"
    camp = C.load(CAMPAIGN)
    t0 = time.monotonic()
    expected = {c.digest(): dumps_result(run_direct(c)) for c in camp.runs}
    run_s = (time.monotonic() - t0) / len(camp.runs)  # this machine's time for one run
    rng = random.Random(5)
    kills = 0
    partial = 0
    # a session's own start (its git lookups, campaign.json) before its first run: measured
    # on a first attempt that is killed only once a run is stored (on a busy machine it took
    # longer than every kill's wait, and no kill landed among the stores)
    proc = _spawn(CAMPAIGN_RUNNER, str(spec), str(out))
    assert proc.stdout.readline().strip() == b"ready"
    ready = time.monotonic()
    while not list((out / "runs").glob("*.json")) and time.monotonic() - ready < 120:
        time.sleep(0.01)
    start_s = time.monotonic() - ready - run_s
    _kill_group(proc)
    partial += _check_store(out, expected)
    first = len(list((out / "runs").glob("*.json")))
    for _ in range(30):
        if not R.pending_runs(camp, out):
            break
        proc = _spawn(CAMPAIGN_RUNNER, str(spec), str(out))
        assert proc.stdout.readline().strip() == b"ready"
        # kills among the runs and their stores; at most 2 runs per attempt, so that a child
        # faster than the measured run_s (a machine whose load fell) still takes >= 10 kills
        time.sleep(rng.uniform(0.0, max(0.0, start_s) + 2 * run_s))
        if proc.poll() is None:
            kills += 1
        _kill_group(proc)
        partial += _check_store(out, expected)
    stored_under_kills = len(list((out / "runs").glob("*.json")))
    # the last resume, not killed, finishes the campaign from what the kills left
    proc = _spawn(CAMPAIGN_RUNNER, str(spec), str(out))
    stdout, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0 and b"done" in stdout
    partial += _check_store(out, expected)
    stored = sorted(p.stem for p in (out / "runs").glob("*.json"))
    print(
        f"campaign killed {kills} times ({stored_under_kills} of {len(expected)} runs stored "
        f"between kills); partial files found: {partial}"
    )
    assert kills >= 10
    assert stored_under_kills > first  # the kills did land among stores, not only at start-up
    assert partial == 0
    assert stored == sorted(expected)  # every run stored exactly as a clean run makes it
    meta = json.loads((out / "campaign.json").read_text())
    assert len(meta["sessions"]) >= 2  # killed sessions that got to start are recorded too
