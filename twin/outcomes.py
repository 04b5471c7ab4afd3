"""The paper's headline experiments and its stated outcomes, checked against this twin.

    swarm-twin outcomes --seeds 10 --duration 900 --out docs/results.md

Runs ``ideal``; ``motor``, ``excavation``, ``sensor`` with 5 faulty robots with and without PFDDR;
``combined`` with and without PFDDR; each over ``--seeds`` seeds, in local worker processes with
the direct transport (the same world and agent code as every other mode). Prints a markdown
table of means and, for each outcome the paper reports (MODEL_NOTES, last section), whether our
numbers reproduce it. Every run is kept as a results file under ``--runs-dir``
(a campaign: see ``twin.campaign``), so an interrupted report resumes where it stopped.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

from twin.config import RunConfig

GROUPS: list[tuple[str, dict[str, Any]]] = [
    ("ideal", dict(scenario="ideal", faulty=0, pfddr=False)),
    ("motor, no PFDDR", dict(scenario="motor", faulty=5, pfddr=False)),
    ("motor, PFDDR", dict(scenario="motor", faulty=5, pfddr=True)),
    ("excavation, no PFDDR", dict(scenario="excavation", faulty=5, pfddr=False)),
    ("excavation, PFDDR", dict(scenario="excavation", faulty=5, pfddr=True)),
    ("sensor, no PFDDR", dict(scenario="sensor", faulty=5, pfddr=False)),
    ("sensor, PFDDR", dict(scenario="sensor", faulty=5, pfddr=True)),
    ("combined, no PFDDR", dict(scenario="combined", faulty=0, pfddr=False)),
    ("combined, PFDDR", dict(scenario="combined", faulty=0, pfddr=True)),
]


def run_all(seeds: int, duration: float, workers: int, runs_dir: Path) -> dict[str, list[dict]]:
    """Every group over seeds 0..seeds-1, as a campaign (stored per run, resumable)."""
    from twin.campaign import Campaign, run_campaign

    jobs = [(name, RunConfig(seed=seed, duration=duration, run_id="outcomes", **fields))
            for name, fields in GROUPS for seed in range(seeds)]
    run_campaign(Campaign("outcomes", [cfg for _, cfg in jobs]), runs_dir, workers)
    out: dict[str, list[dict]] = {name: [] for name, _ in GROUPS}
    for name, cfg in jobs:
        path = Path(runs_dir) / "runs" / f"{cfg.digest()}.json"
        if path.is_file():
            out[name].append(json.loads(path.read_text()))
    return out


def _mean(xs: list[float]) -> float:
    return statistics.fmean(xs) if xs else float("nan")


def table(groups: dict[str, list[dict]]) -> str:
    lines = [
        "| experiment | runs | blocks | power % | depleted (total) | detections / run "
        "| mean dc at detection (sensor / motor / excavation) | tunnel depth m "
        "| unlocalised s/robot |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, runs in groups.items():
        det = [d for r in runs for d in r["detections"]]

        def dc(sub: str, det: list = det) -> str:
            xs = [d["dc"] for d in det if d["subsystem"] == sub]
            return f"{_mean(xs):.2f}" if xs else "-"

        unloc = _mean([rb["time_unlocalised_s"] for r in runs for rb in r["robots"]])
        lines.append(
            f"| {name} | {len(runs)} | {_mean([r['blocks_excavated'] for r in runs]):.1f} "
            f"| {_mean([r['power_consumed_pct'] for r in runs]):.0f} "
            f"| {sum(r['robots_depleted'] for r in runs)} "
            f"| {len(det) / max(1, len(runs)):.1f} | {dc('sensor')} / {dc('motor')} / "
            f"{dc('excavation')} | {_mean([r['tunnel_depth_m'] for r in runs]):.2f} "
            f"| {unloc:.0f} |"
        )
    return "\n".join(lines)


def checks(g: dict[str, list[dict]]) -> list[tuple[str, bool, str]]:
    """Each outcome the paper states, our figure, and whether it holds."""

    def blocks(name: str) -> float:
        return _mean([r["blocks_excavated"] for r in g[name]])

    def depleted(name: str) -> int:
        return sum(r["robots_depleted"] for r in g[name])

    def power(name: str) -> float:
        return _mean([r["power_consumed_pct"] for r in g[name]])

    pf = [n for n in g if n.endswith(", PFDDR")]
    sensor_dc = [d["dc"] for r in g["sensor, PFDDR"] + g["combined, PFDDR"]
                 for d in r["detections"] if d["subsystem"] == "sensor"]
    motor_dc = [d["dc"] for r in g["motor, PFDDR"] for d in r["detections"]
                if d["subsystem"] == "motor"]
    exc_dc = [d["dc"] for r in g["excavation, PFDDR"] for d in r["detections"]
              if d["subsystem"] == "excavation"]
    ideal_flags = sum(len(r["detections"]) for r in g["ideal"])
    below = sum(x < 0.3 for x in motor_dc) / max(1, len(motor_dc))
    return [
        ("PFDDR: 0 robots depleted in every run",
         all(r["robots_depleted"] == 0 for n in pf for r in g[n]),
         ", ".join(f"{n}: {depleted(n)}" for n in pf)),
        ("unprotected motor and combined runs lose robots",
         depleted("motor, no PFDDR") > 0 and depleted("combined, no PFDDR") > 0,
         f"motor: {depleted('motor, no PFDDR')}, combined: {depleted('combined, no PFDDR')}"),
        ("PFDDR excavates more than no PFDDR for motor faults",
         blocks("motor, PFDDR") > blocks("motor, no PFDDR"),
         f"{blocks('motor, PFDDR'):.1f} vs {blocks('motor, no PFDDR'):.1f}"),
        ("PFDDR excavates more than no PFDDR for excavation faults",
         blocks("excavation, PFDDR") > blocks("excavation, no PFDDR"),
         f"{blocks('excavation, PFDDR'):.1f} vs {blocks('excavation, no PFDDR'):.1f}"),
        ("ideal runs raise no fault flag", ideal_flags == 0, f"{ideal_flags} flags"),
        ("sensor detections average near dc 0.16",
         0.10 <= _mean(sensor_dc) <= 0.25, f"mean {_mean(sensor_dc):.3f} over {len(sensor_dc)}"),
        ("motor faults mostly caught below dc 0.3", below > 0.5,
         f"{100 * below:.0f}% of {len(motor_dc)} below 0.3"),
        ("excavation faults caught later than motor faults (paper: usually > 0.4)",
         _mean(exc_dc) > _mean(motor_dc), f"mean {_mean(exc_dc):.2f} vs {_mean(motor_dc):.2f}"),
        ("combined: PFDDR blocks closer to ideal than without",
         abs(blocks("combined, PFDDR") - blocks("ideal"))
         < abs(blocks("combined, no PFDDR") - blocks("ideal")),
         f"ideal {blocks('ideal'):.1f}, PFDDR {blocks('combined, PFDDR'):.1f}, "
         f"none {blocks('combined, no PFDDR'):.1f}"),
        ("combined: power with PFDDR well above ideal (paper: almost twice)",
         power("combined, PFDDR") > 1.2 * power("ideal"),
         f"{power('combined, PFDDR'):.0f}% vs {power('ideal'):.0f}%"),
        ("sensor degradation hurts least (no PFDDR)",
         blocks("sensor, no PFDDR") >= max(blocks("motor, no PFDDR"),
                                           blocks("excavation, no PFDDR")),
         f"sensor {blocks('sensor, no PFDDR'):.1f}, motor {blocks('motor, no PFDDR'):.1f}, "
         f"excavation {blocks('excavation, no PFDDR'):.1f}"),
        ("excavation-degraded robots still get home (no depletion)",
         depleted("excavation, no PFDDR") == 0, f"{depleted('excavation, no PFDDR')} depleted"),
        ("tunnel depth in 15 min never more than about 1.6 m (we allow 25 %)",
         max(r["tunnel_depth_m"] for rs in g.values() for r in rs) <= 2.0,
         f"max {max(r['tunnel_depth_m'] for rs in g.values() for r in rs):.2f} m"),
    ]


def report(groups: dict[str, list[dict]], seeds: int, duration: float, wall_s: float) -> str:
    rows = "\n".join(f"| {what} | {'yes' if ok else '**no**'} | {fig} |"
                     for what, ok, fig in checks(groups))
    return (
        f"# The paper's outcomes, reproduced\n\n"
        f"{seeds} seeds per experiment, {duration:.0f} simulated s, 5 robots, lockstep "
        f"(direct transport; identical to the multi-process twin). Wall time {wall_s:.0f} s on "
        f"{os.cpu_count()} cores. Regenerate with "
        f"`swarm-twin outcomes --seeds {seeds} --duration {duration:.0f}`.\n\n"
        f"{table(groups)}\n\n| outcome (MODEL_NOTES) | reproduced | our figure |\n|---|---|---|\n"
        f"{rows}\n"
    )


def main(seeds: int, duration: float, workers: int, out: str | None, runs_dir: str) -> int:
    t0 = time.monotonic()
    groups = run_all(seeds, duration, workers, Path(runs_dir))
    text = report(groups, seeds, duration, time.monotonic() - t0)
    print(text)
    if out:
        from twin.results import atomic_write_bytes

        atomic_write_bytes(out, text.encode())
    return 0
