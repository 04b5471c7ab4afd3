"""Soak: ``swarm-twin up`` for a long time at a real-time factor; do its processes grow?

    python -m bench.soak [--minutes 30] [--speed 4] [--sample-s 15] [--warmup-min 5]
                         [--out soak.json]

Starts ``up`` (world, dashboard and one agent process per robot) on free loopback ports and
samples every process of it from /proc: resident memory, threads, open files; and the run's
simulated time from its RunInfo on the bus. At the end it prints, over the samples after the
warm-up, the growth of each (issue 12's soak: resident memory flat, < 5 % growth; no growth in
threads or open files) and the real-time factor reached, and writes every sample to ``--out``
(atomically), and ``up``'s own output to ``--out``.log. The dashboard's event log is bounded
by construction (a deque of ``dashboard.bus.EVENT_LOG_LEN``), and the soak reports its length.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import zenoh

from twin.experiments.files import atomic_write_bytes
from twin.protocol.process import terminate_as_interrupt
from twin.protocol.transport import free_tcp_endpoint, zenoh_config
from twin.protocol.wire import Keys, RunInfo, decode

LIMIT_GROWTH = 0.05  # the bound on resident memory after warm-up


def _proc(pid: int) -> dict | None:
    """Resident kB, threads and open files of one process, or None if it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None
    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
    return {
        "rss_kb": int(fields["VmRSS"].split()[0]),
        "threads": int(fields["Threads"]),
        "fds": fds,
    }


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def sample(pid: int) -> dict:
    """The whole of ``up``: its own process and every child (the agents)."""
    procs = {p: _proc(p) for p in [pid, *_children(pid)]}
    procs = {p: v for p, v in procs.items() if v is not None}
    return {
        "processes": len(procs),
        **{k: sum(v[k] for v in procs.values()) for k in ("rss_kb", "threads", "fds")},
    }


def growth(samples: list[dict], warmup_s: float) -> dict:
    """First and last sample after the warm-up, and the relative growth of each measure."""
    after = [s for s in samples if s["wall_s"] >= warmup_s] or samples[-1:]
    first, last = after[0], after[-1]
    out = {"from_wall_s": first["wall_s"], "to_wall_s": last["wall_s"]}
    for k in ("rss_kb", "threads", "fds"):
        out[k] = {
            "first": first[k],
            "last": last[k],
            "max": max(s[k] for s in after),
            "growth": (last[k] - first[k]) / first[k] if first[k] else 0.0,
        }
    sim = [s for s in after if s["sim_s"] is not None]
    if len(sim) >= 2 and sim[-1]["wall_s"] > sim[0]["wall_s"]:
        out["real_time_factor"] = (sim[-1]["sim_s"] - sim[0]["sim_s"]) / (
            sim[-1]["wall_s"] - sim[0]["wall_s"]
        )
    return out


def _watch(up: subprocess.Popen, endpoint: str, minutes: float, sample_s: float) -> list[dict]:
    """Sample ``up`` every ``sample_s`` for ``minutes``, or until it ends or we are stopped
    (Ctrl-C, or a kill: the samples so far are kept)."""
    latest: dict = {}
    samples: list[dict] = []
    session = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
    sub = session.declare_subscriber(
        Keys("default").world_run,
        lambda s: latest.update(info=decode(RunInfo, s.payload.to_bytes())),
    )
    start = time.monotonic()
    signal.signal(signal.SIGTERM, terminate_as_interrupt)
    try:
        while (wall := time.monotonic() - start) < 60.0 * minutes and up.poll() is None:
            info = latest.get("info")
            row = {"wall_s": round(wall, 1), "sim_s": info.t if info else None, **sample(up.pid)}
            samples.append(row)
            print(
                f"  {wall / 60:5.1f} min  sim {row['sim_s'] or 0:7.0f} s  "
                f"{row['processes']} processes  rss {row['rss_kb'] / 1024:6.1f} MiB  "
                f"threads {row['threads']}  fds {row['fds']}",
                flush=True,
            )
            time.sleep(sample_s)
    except KeyboardInterrupt:
        print(f"stopped after {(time.monotonic() - start) / 60:.1f} min", flush=True)
    finally:
        sub.undeclare()
        session.close()
    return samples


def _print_growth(g: dict, a: argparse.Namespace) -> None:
    """The growth after the warm-up, on one line."""
    from dashboard.bus import EVENT_LOG_LEN

    if g:
        print(
            f"after {a.warmup_min:g} min of warm-up: resident memory "
            f"{100 * g['rss_kb']['growth']:+.1f} % (limit {100 * LIMIT_GROWTH:.0f} %), threads "
            f"{g['threads']['first']} -> {g['threads']['last']}, open files "
            f"{g['fds']['first']} -> {g['fds']['last']}, real-time factor "
            f"{g.get('real_time_factor', 0.0):.2f} of {a.speed:g}; dashboard event log at most "
            f"{EVENT_LOG_LEN} events; samples: {a.out}"
        )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m bench.soak",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--minutes", type=float, default=30.0, help="wall minutes (default: 30)")
    p.add_argument("--speed", type=float, default=4.0, help="real-time factor (default: 4)")
    p.add_argument(
        "--sample-s", type=float, default=15.0, help="seconds between samples (default: 15)"
    )
    p.add_argument(
        "--warmup-min",
        type=float,
        default=5.0,
        help="wall minutes before growth is counted (default: 5)",
    )
    p.add_argument("--out", default="soak.json", help="every sample, as JSON (default: soak.json)")
    return p


def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    endpoint, port = free_tcp_endpoint(), free_tcp_endpoint().rsplit(":", 1)[1]
    log = open(f"{a.out}.log", "w")  # up's own lines (and the agents'), kept apart
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "twin.launch",
            "up",
            "--speed",
            str(a.speed),
            "--listen",
            endpoint,
            "--port",
            port,
            "--duration",
            "864000",
        ],
        stdout=log,
        stderr=log,
        start_new_session=True,
    )
    try:
        samples = _watch(up, endpoint, a.minutes, a.sample_s)
    finally:
        if up.poll() is None:
            os.killpg(up.pid, signal.SIGINT)
            try:
                up.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(up.pid, signal.SIGKILL)
        log.close()
    from dashboard.bus import EVENT_LOG_LEN

    report = {
        "minutes": a.minutes,
        "speed": a.speed,
        "exit_code": up.returncode,
        "event_log_len": EVENT_LOG_LEN,
        "after_warmup": growth(samples, 60.0 * a.warmup_min) if samples else {},
        "samples": samples,
    }
    atomic_write_bytes(a.out, json.dumps(report, indent=1).encode())
    _print_growth(report["after_warmup"], a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
