"""Real-time factor of the twin against swarm size, in both clocks, the way `swarm-twin run` runs.

    python -m bench.scaling [--robots 5,10,20,50] [--duration 30] [--speed 100]
                            [--out FILE.json] [--plot FILE.png]

Per swarm size, on the scaling site (combined scenario, PFDDR on, a 1.6 m corridor, 15 m of
soil):

* ``lockstep``: the world and one agent OS process per robot over zenoh on loopback
  (:func:`twin.launch.runner.run_multiprocess`), as fast as the slowest agent lets it go;
* ``realtime``: the same, paced to the wall clock at ``--speed`` (a speed above what the machine
  can do: the factor it reaches is the most the paced twin can give); then at 1x for
  ``--realtime-1x`` simulated seconds, to say whether it keeps up with the wall clock;
* ``direct``: world and agents in one thread with no transport
  (:func:`twin.experiments.lockstep.run_direct`, what campaigns run), for reference.

The factor is simulated seconds per wall second over the run itself: from the world's first
progress report (all agents have joined) to its last, so process start-up is left out. It is
a figure of this machine at its current load; the ratios between the modes compare anywhere.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from twin.experiments.files import atomic_write_bytes
from twin.experiments.lockstep import run_direct
from twin.launch.runner import run_multiprocess
from twin.protocol.config import RunConfig

#: The scaling campaign's site (campaigns/scaling.toml).
SITE = {"scenario": "combined", "pfddr": True, "tunnel_width_m": 1.6, "soil_length_m": 15.0}
#: A paced run keeps up when it reaches this share of the factor it was asked for.
KEEPS_UP = 0.95


class _Clock:
    """Wall time of the world's progress reports: the run's own span, start-up excluded."""

    def __init__(self):
        self.first: tuple[float, float] | None = None
        self.last: tuple[float, float] | None = None

    def __call__(self, t: float, _duration: float) -> None:
        now = time.perf_counter()
        if self.first is None:
            self.first = (t, now)
        self.last = (t, now)

    def factor(self) -> float:
        if self.first is None or self.last is None or self.last[1] <= self.first[1]:
            return float("nan")
        return (self.last[0] - self.first[0]) / (self.last[1] - self.first[1])


def measure(
    mode: str,
    robots: int,
    duration: float,
    speed: float,
    seed: int,
    agents_per_process: int = 1,
    agent_niceness: int = 0,
) -> dict[str, Any]:
    """One run; returns its real-time factor, wall time and a few outcomes (agent processes
    of ``agents_per_process`` robots each, ``agent_niceness`` below this one, in the
    multi-process modes)."""
    clock = "realtime" if mode.startswith("realtime") else "lockstep"
    config = RunConfig(
        **SITE,
        robots=robots,
        seed=seed,
        duration=duration,
        clock=clock,
        speed=speed if clock == "realtime" else 1.0,
        run_id=f"bench-scaling-{os.getpid()}-{robots}-{mode}",
    )
    progress = _Clock()
    runner: Callable[..., dict[str, Any]] = run_direct if mode == "direct" else run_multiprocess
    t0, c0 = time.perf_counter(), time.process_time()
    kw = (
        {}
        if mode == "direct"
        else {"agents_per_process": agents_per_process, "agent_niceness": agent_niceness}
    )
    result = runner(config, progress=progress, **kw)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {
        "mode": mode, "robots": robots, "clock": clock, "duration_s": duration,
        "speed": config.speed if clock == "realtime" else None,
        "rtf": progress.factor(), "wall_s": wall, "main_cpu_s": cpu,
        "blocks_excavated": result["blocks_excavated"], "ticks": result["ticks"],
    }  # fmt: skip
    if clock == "realtime":
        out["keeps_up"] = bool(out["rtf"] >= KEEPS_UP * config.speed)
    return out


def table(rows: list[dict[str, Any]]) -> str:
    sizes = sorted({r["robots"] for r in rows})
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    by = {(r["mode"], r["robots"]): r for r in rows}
    lines = [f"{'robots':>7}" + "".join(f"{m:>16}" for m in modes)]
    for n in sizes:
        cells = []
        for m in modes:
            r = by.get((m, n))
            if r is None:
                cells.append(f"{'-':>16}")
                continue
            tag = "" if "keeps_up" not in r else (" ok" if r["keeps_up"] else " slow")
            cells.append(f"{r['rtf']:>12.2f}x{tag:<3}")
        lines.append(f"{n:>7}" + "".join(cells))
    if "direct" in modes and "lockstep" in modes:
        lines.append(
            "# lockstep / direct: "
            + ", ".join(
                f"{n}: {by[('lockstep', n)]['rtf'] / by[('direct', n)]['rtf']:.2f}"
                for n in sizes
                if ("lockstep", n) in by and ("direct", n) in by
            )
        )
    if "lockstep" in modes and "realtime" in modes:
        lines.append(
            "# realtime (asked fast) / lockstep: "
            + ", ".join(
                f"{n}: {by[('realtime', n)]['rtf'] / by[('lockstep', n)]['rtf']:.2f}"
                for n in sizes
                if ("realtime", n) in by and ("lockstep", n) in by
            )
        )
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    labels = {
        "direct": "direct (one thread, no transport)",
        "lockstep": "lockstep (agent processes, zenoh)",
        "realtime": "realtime, asked {speed:g}x (agent processes, zenoh)",
        "realtime-1x": "realtime, asked 1x",
    }
    for mode, marker in (
        ("direct", "o"),
        ("lockstep", "s"),
        ("realtime", "^"),
        ("realtime-1x", "v"),
    ):
        rs = sorted((r for r in rows if r["mode"] == mode), key=lambda r: r["robots"])
        if rs:
            label = labels[mode].format(speed=rs[0]["speed"] or 0)
            ax.plot([r["robots"] for r in rs], [r["rtf"] for r in rs], marker=marker, label=label)
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_yscale("log")
    sizes = sorted({r["robots"] for r in rows})
    ax.set_xticks(sizes, [str(n) for n in sizes])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("robots")
    ax.set_ylabel("real-time factor (simulated s / wall s)")
    ax.set_title(f"swarm-twin speed against swarm size ({os.cpu_count()} cores)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    os.replace(tmp, path)


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        msg = f"{text!r} is not a comma-separated list of integers"
        raise argparse.ArgumentTypeError(msg) from None
    if not sizes or any(not 1 <= n <= 50 for n in sizes):
        raise argparse.ArgumentTypeError(f"{text!r}: every swarm size must be in 1..50")
    return sizes


def _positive(text: str) -> float:
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return v


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m bench.scaling",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--robots",
        type=_sizes,
        default=[5, 10, 20, 50],
        help="swarm sizes, comma-separated, each in 1..50 (default 5,10,20,50)",
    )
    p.add_argument(
        "--duration",
        type=_positive,
        default=30.0,
        help="simulated seconds of each lockstep, fast realtime and direct run",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=100.0,
        help="speed the fast realtime run asks for, in [0.01, 1000] (default 100)",
    )
    p.add_argument(
        "--realtime-1x",
        type=float,
        default=10.0,
        dest="realtime_1x",
        help="simulated (= wall) seconds of the 1x realtime run; 0 skips it",
    )
    p.add_argument(
        "--modes",
        default="direct,lockstep,realtime,realtime-1x",
        help="comma-separated, of direct, lockstep, realtime, realtime-1x",
    )
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, help="write the measurements as JSON here")
    p.add_argument("--plot", type=Path, help="draw the curve into this PNG")
    return p


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    if not 0.01 <= args.speed <= 1000.0:
        p.error(f"argument --speed: {args.speed:g} must be in [0.01, 1000]")
    if args.realtime_1x < 0:
        p.error(f"argument --realtime-1x: {args.realtime_1x:g} must be >= 0")
    allowed = ("direct", "lockstep", "realtime", "realtime-1x")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    for m in modes:
        if m not in allowed:
            p.error(f"argument --modes: {m!r} is not one of {', '.join(allowed)}")
    if args.realtime_1x == 0 and "realtime-1x" in modes:
        modes.remove("realtime-1x")
    host = (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, load {os.getloadavg()[0]:.1f}"
    )
    print(f"# {host}")
    print(f"# site: {SITE}; {args.duration:g} simulated s per run, realtime asks {args.speed:g}x")
    rows = []
    for n in args.robots:
        for m in modes:
            duration = args.realtime_1x if m == "realtime-1x" else args.duration
            speed = 1.0 if m == "realtime-1x" else args.speed
            r = measure(m, n, duration, speed, args.seed)
            rows.append(r)
            print(
                f"  {n:>3} robots  {m:<12} {r['rtf']:9.2f}x  ({r['wall_s']:.1f} s wall)", flush=True
            )
    print(table(rows))
    if args.out:
        doc = {
            "host": host,
            "site": SITE,
            "duration_s": args.duration,
            "speed": args.speed,
            "keeps_up_share": KEEPS_UP,
            "runs": rows,
        }
        atomic_write_bytes(args.out, (json.dumps(doc, indent=2) + "\n").encode())
    if args.plot:
        plot(rows, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
