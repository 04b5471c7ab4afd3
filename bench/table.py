"""Every row of the speed table (issue 14), measured in one run: factors, targets, peak memory.

    python -m bench.table [--quick] [--rows direct,in-memory,...] [--out FILE.json]

Each row runs in a fresh Python process of its own, so its peak resident memory is its own
(the process's, and the largest of its children's: an agent process). The rows (5 robots,
combined, PFDDR, the paper's site, unless the row says otherwise):

* ``direct``: world and agents in one thread, no transport (what campaigns run);
* ``direct-50``: the same with 50 robots on the scaling site;
* ``in-memory``: world and agents as threads on one shared in-memory zenoh session;
* ``lockstep``: the world and one agent OS process per robot over zenoh on loopback;
* ``realtime-N``: the realtime clock at 1x with N robots, one process per agent: does it keep
  up (at least 95 % of the wall clock)?
* ``realtime-30-niced``: ``realtime-30`` with the agent processes 5 below the world's priority
  (``twin.launch.runner.AGENT_NICENESS``, not the default);
* ``realtime-50-hosted``: the same with 50 robots, all their agents in one agent process
  (``--agents-per-process 50``), each agent still on its own zenoh session (on 2 cores the
  fewer agent processes the better: docs/performance.md);
* ``campaign``: the paper's 390 runs of 900 s on every core, estimated from the ``direct``
  row (each core runs one run at a time; process start-up left out), beside the wall time the
  stored campaign (docs/results/paper/campaign.json) took.

A factor is simulated seconds per wall second of the whole run (start-up included, as a user
waits for it). Figures are this machine's at its current load (printed); the ratios between
rows compare anywhere. Nothing here is asserted: a missed target is printed as missed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PAPER_RUNS, PAPER_RUN_S = 390, 900.0


@dataclass(frozen=True)
class Row:
    name: str
    what: str
    target: float  # the target (a factor; for realtime rows, 1 = keeps up)
    robots: int
    duration: float  # simulated seconds (--quick: a fifth)
    transport: str  # direct, in-memory, lockstep, realtime
    agents_per_process: int = 1
    agent_niceness: int = 0  # the agents this far below the world (twin.launch.runner)


ROWS = [
    Row("direct", "direct (one thread, no transport), 5 robots", 100.0, 5, 300.0, "direct"),
    Row("direct-50", "direct, 50 robots (scaling site)", 10.0, 50, 20.0, "direct"),
    Row("in-memory", "one shared in-memory zenoh session", 25.0, 5, 60.0, "in-memory"),
    Row("lockstep", "separate agent processes, lockstep", 10.0, 5, 60.0, "lockstep"),
    Row("realtime-20", "realtime at 1x, 20 robots, a process each", 1.0, 20, 10.0, "realtime"),
    Row("realtime-30", "realtime at 1x, 30 robots, a process each", 1.0, 30, 10.0, "realtime"),
    Row("realtime-50", "realtime at 1x, 50 robots, a process each", 1.0, 50, 10.0, "realtime"),
    Row(
        "realtime-30-niced",
        "realtime at 1x, 30 robots, a process each, agents 5 below",
        1.0,
        30,
        10.0,
        "realtime",
        agent_niceness=5,
    ),  # fmt: skip
    Row(
        "realtime-50-hosted",
        "realtime at 1x, 50 robots, 10 agents per process",
        1.0,
        50,
        10.0,
        "realtime",
        10,
    ),  # fmt: skip
]
BY_NAME = {r.name: r for r in ROWS}


def measure(row: Row, duration: float) -> dict[str, Any]:
    """Run ``row`` here (in this process) and return its figures."""
    from bench.scaling import KEEPS_UP, SITE
    from bench.scaling import measure as scaling_measure
    from twin.experiments.lockstep import run_direct
    from twin.launch.runner import run_in_process, run_multiprocess
    from twin.protocol.config import RunConfig

    if row.transport == "realtime":
        r = scaling_measure(
            "realtime-1x", row.robots, duration, 1.0, 1, row.agents_per_process, row.agent_niceness
        )
        factor, ok = r["rtf"], bool(r["rtf"] >= KEEPS_UP)
    else:
        site = SITE if row.robots > 5 else {"scenario": "combined", "pfddr": True}
        config = RunConfig(
            **site, robots=row.robots, seed=1, duration=duration, run_id=f"bench-{os.getpid()}"
        )
        runner = {"direct": run_direct, "in-memory": run_in_process, "lockstep": run_multiprocess}
        t0 = time.perf_counter()
        runner[row.transport](config)
        factor = duration / (time.perf_counter() - t0)
        ok = factor >= row.target
    kb_self = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kb_child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {
        "row": row.name, "robots": row.robots, "duration_s": duration, "factor": factor,
        "target": row.target, "met": ok, "rss_mib": kb_self / 1024.0,
        "child_rss_mib": kb_child / 1024.0,
    }  # fmt: skip


def _in_child(name: str, duration: float) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), SWARM_TWIN_LOG="ERROR")
    cmd = [sys.executable, "-m", "bench.table", "--row", name, "--duration", str(duration)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=3600)
    if done.returncode != 0:
        return {"row": name, "error": (done.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def _line(row: Row, r: dict[str, Any]) -> str:
    if "error" in r:
        return f"{row.what:<46} failed: {r['error']}"
    unit = "x" if row.transport != "realtime" else "x of 1x"
    verdict = "met" if r["met"] else "MISSED"
    rss = f"{r['rss_mib']:6.0f} MiB" + (
        f" (+ {r['child_rss_mib']:.0f} MiB per agent process)" if r["child_rss_mib"] > 1 else ""
    )
    return f"{row.what:<46} {r['factor']:8.2f}{unit:<8} target {row.target:g}  {verdict:<6}  {rss}"


def _campaign(direct: dict[str, Any] | None) -> str:
    cores = os.cpu_count() or 1
    stored = ROOT / "docs" / "results" / "paper" / "campaign.json"
    measured = ""
    if stored.is_file():
        sessions = json.loads(stored.read_text()).get("sessions", [])
        wall = sum(s.get("wall_s", 0.0) for s in sessions)
        if wall:
            measured = f"; the stored campaign took {wall / 60:.0f} min"
    if not direct or "error" in direct:
        return "paper campaign: no estimate (the direct row did not run)" + measured
    minutes = PAPER_RUNS * PAPER_RUN_S / (direct["factor"] * cores) / 60.0
    verdict = "met" if minutes <= 30.0 else "MISSED"
    return (
        f"{'the paper campaign, 390 x 900 s, every core':<46} {minutes:8.0f} min "
        f"(estimate from the direct row on {cores} cores) target 30  {verdict}{measured}"
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m bench.table",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--rows", default=",".join(BY_NAME), help="comma-separated, of " + ", ".join(BY_NAME)
    )
    p.add_argument("--quick", action="store_true", help="each run a fifth as long")
    p.add_argument("--out", type=Path, help="also write every row as JSON here")
    p.add_argument("--row", help=argparse.SUPPRESS)  # one row, in this process (the child)
    p.add_argument("--duration", type=float, help=argparse.SUPPRESS)
    return p


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    if args.row:
        print(json.dumps(measure(BY_NAME[args.row], args.duration)))
        return 0
    names = [n.strip() for n in args.rows.split(",") if n.strip()]
    for n in names:
        if n not in BY_NAME:
            p.error(f"argument --rows: {n!r} is not one of {', '.join(BY_NAME)}")
    print(
        f"# {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}, "
        f"load {os.getloadavg()[0]:.1f} at the start"
    )
    results = {}
    for n in names:
        row = BY_NAME[n]
        duration = (
            row.duration / 5.0 if args.quick and row.transport != "realtime" else row.duration
        )
        results[n] = _in_child(n, duration)
        print(_line(row, results[n]), flush=True)
    if "direct" in results:
        print(_campaign(results["direct"]))
    print(f"# load {os.getloadavg()[0]:.1f} at the end")
    if args.out:
        from twin.experiments.files import atomic_write_bytes

        atomic_write_bytes(args.out, json.dumps(list(results.values()), indent=1).encode())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
