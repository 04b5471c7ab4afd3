"""The beyond-the-paper page's numbers: pure functions of stored run dicts, no I/O.

Grouping runs into arms (pfddr, detector, diagnostics), per-run figures (mean dc at detection,
detection-to-repair delays), per-group ones (false alarms, unrepaired detections, shares below a
dc, mean and sample sd), item 3's target decisions, what varies between scaling runs, and the
order of bench.scaling's modes.

Statistics: "a ± b" is the mean and sample standard deviation over the runs (seeds) of one
configuration (a lone run: its value); a per-run figure of a subsystem (mean dc at detection,
detection-to-repair time) is first averaged within the run. Shares below a dc are pooled over
every detection of the configuration's runs. dc at detection leaves out false alarms (true
dc < 0.05, counted apart), as the paper's figure does.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial
from typing import Any

from twin.protocol import params as P
from twin.protocol.config import RunConfig

SUBSYSTEMS = P.SUBSYSTEMS
LATE_DC = 0.3  # the paper's "caught late" line and the trend detector's horizon
TARGET_DC = 0.2
TARGET_POWER_X = 1.3
TARGET_BLOCKS_X = 0.9
TARGET_EXCAVATION_SHARE = 0.9

Arm = tuple[bool, str, str]  # (pfddr, detector, diagnostics)
CONTROL: Arm = (False, "median", "off")
MEDIAN: Arm = (True, "median", "off")
REACTIVE: Arm = (True, "reactive", "off")
TREND: Arm = (True, "trend", "off")
MEDIAN_DIAG: Arm = (True, "median", "periodic")
TREND_DIAG: Arm = (True, "trend", "periodic")
ARM_ORDER = (CONTROL, MEDIAN, REACTIVE, TREND, MEDIAN_DIAG, TREND_DIAG)


def cfg(run: dict, key: str, default: Any) -> Any:
    return run.get("config", {}).get(key, default)


def arm(run: dict) -> Arm:
    return (
        bool(cfg(run, "pfddr", True)),
        str(cfg(run, "detector", "median")),
        str(cfg(run, "diagnostics", "off")),
    )


def label(a: Arm) -> str:
    pfddr, detector, diagnostics = a
    if not pfddr:
        name = "no PFDDR (control)" if detector == "median" else f"no PFDDR ({detector})"
    else:
        name = {"median": "PFDDR (median)"}.get(detector, detector)
    return name + (" + periodic diagnostics" if diagnostics == "periodic" else "")


def by_arm(runs: Iterable[dict], scenario: str) -> dict[Arm, list[dict]]:
    out: dict[Arm, list[dict]] = {}
    for r in runs:
        if cfg(r, "scenario", "") == scenario:
            out.setdefault(arm(r), []).append(r)
    order = {a: i for i, a in enumerate(ARM_ORDER)}
    return dict(sorted(out.items(), key=lambda kv: (order.get(kv[0], len(order)), kv[0])))


def run_detections(run: dict, subsystem: str | None = None, false_alarms: bool = False) -> list:
    return [
        d
        for d in run.get("detections", [])
        if isinstance(d, dict)
        and (subsystem is None or d.get("subsystem") == subsystem)
        and bool(d.get("false_alarm", False)) == false_alarms
    ]


def run_mean_dc(run: dict, subsystem: str) -> float | None:
    xs = [float(d["dc"]) for d in run_detections(run, subsystem) if "dc" in d]
    return statistics.fmean(xs) if xs else None


def repair_delays(run: dict) -> list[float]:
    return [
        float(d["repaired_t"]) - float(d["t"])
        for d in run_detections(run)
        if d.get("repaired_t") is not None and "t" in d
    ]


def run_repair_delay(run: dict) -> float | None:
    xs = repair_delays(run)
    return statistics.fmean(xs) if xs else None


def unrepaired(runs: list[dict]) -> int | None:
    """Detections never repaired, or None if the runs' detections do not record repairs (runs
    stored before ``repaired_t``)."""
    dets = [d for r in runs for d in run_detections(r)]
    if dets and not any("repaired_t" in d for d in dets):
        return None
    return sum(1 for d in dets if "repaired_t" in d and d["repaired_t"] is None)


def false_alarms(runs: list[dict]) -> int:
    return sum(len(run_detections(r, false_alarms=True)) for r in runs)


def share_below(runs: list[dict], subsystem: str, dc: float = LATE_DC) -> tuple[float | None, int]:
    """Share of the (non-false-alarm) detections of ``subsystem`` with dc below ``dc``, and n."""
    xs = [float(d["dc"]) for r in runs for d in run_detections(r, subsystem) if "dc" in d]
    return (sum(x < dc for x in xs) / len(xs) if xs else None), len(xs)


def values(runs: list[dict], get: Callable[[dict], Any]) -> list[float]:
    out = []
    for r in runs:
        v = get(r)
        if v is not None:
            out.append(float(v))
    return out


def mean_sd(xs: list[float]) -> tuple[float, float] | None:
    if not xs:
        return None
    return statistics.fmean(xs), statistics.stdev(xs) if len(xs) > 1 else 0.0


METRIC_GETTERS = {
    "blocks": lambda r: r.get("blocks_excavated"),
    "power": lambda r: r.get("power_consumed_pct"),
    "depleted": lambda r: r.get("robots_depleted"),
    "chain_breaks": lambda r: r.get("comm_chain_breaks"),
    "localisation_losses": lambda r: r.get("localisation_losses"),
    "deadlocks": lambda r: r.get("deadlocks"),
    "blocks_per_robot": lambda r: _per(r.get("blocks_excavated"), cfg(r, "robots", None)),
    # the swarm's energy (% of one battery) per block dug; a run that dug none has no figure
    "energy_per_block": lambda r: _per(r.get("power_consumed_pct"), r.get("blocks_excavated")),
}


def _per(x: Any, n: Any) -> float | None:
    return None if x is None or not n else float(x) / float(n)


@dataclass(frozen=True)
class Target:
    name: str
    value: str
    met: bool | None  # None: cannot be decided (no data)

    @property
    def verdict(self) -> str:
        return "no data" if self.met is None else "met" if self.met else "not met"


def targets(combined: list[dict], ideal: list[dict], control: list[dict]) -> list[Target]:
    """Item 3's targets for one detector: its combined runs, its ideal runs, and the ideal
    control (scenario ideal, PFDDR off)."""
    out = []
    if combined:
        dep = sum(values(combined, METRIC_GETTERS["depleted"]))
        out.append(Target("0 robots depleted (combined)", f"{dep:.0f}", dep == 0))
    else:
        out.append(Target("0 robots depleted (combined)", "no combined runs", None))
    if ideal:
        fa = false_alarms(ideal)
        out.append(Target("0 false alarms (ideal runs)", str(fa), fa == 0))
    else:
        out.append(Target("0 false alarms (ideal runs)", "no ideal runs", None))
    for sub in SUBSYSTEMS:
        name = f"mean dc at detection < {TARGET_DC}, {sub}"
        m = mean_sd(values(combined, partial(run_mean_dc, subsystem=sub)))
        if not combined:
            out.append(Target(name, "no combined runs", None))
        elif m is None:
            # every subsystem degrades in `combined`: never flagging one is a miss, not a pass
            out.append(Target(name, "never detected", False))
        else:
            out.append(Target(name, f"{m[0]:.3f}", m[0] < TARGET_DC))
    ref_power = mean_sd(values(control, METRIC_GETTERS["power"]))
    ref_blocks = mean_sd(values(control, METRIC_GETTERS["blocks"]))
    power = mean_sd(values(combined, METRIC_GETTERS["power"]))
    blocks = mean_sd(values(combined, METRIC_GETTERS["blocks"]))
    name = f"power ≤ {TARGET_POWER_X}× ideal control"
    if power is None or ref_power is None or ref_power[0] <= 0:
        out.append(Target(name, "no ideal control" if power else "no combined runs", None))
    else:
        x = power[0] / ref_power[0]
        out.append(
            Target(
                name, f"{x:.2f}× ({power[0]:.0f} % vs {ref_power[0]:.0f} %)", x <= TARGET_POWER_X
            )
        )
    name = f"blocks ≥ {TARGET_BLOCKS_X:.0%} of ideal control"
    if blocks is None or ref_blocks is None or ref_blocks[0] <= 0:
        out.append(Target(name, "no ideal control" if blocks else "no combined runs", None))
    else:
        x = blocks[0] / ref_blocks[0]
        out.append(
            Target(name, f"{x:.0%} ({blocks[0]:.1f} vs {ref_blocks[0]:.1f})", x >= TARGET_BLOCKS_X)
        )
    return out


_NOT_VARIANT = {"robots", "pfddr", "seed", "run_id", "clock", "speed"}


def scaling_variant(runs: list[dict]) -> Callable[[dict], str]:
    """What else varies between the scaling runs (scenario, corridor...) as a short text; ""
    for the plain robots x PFDDR design. A field a run's config lacks (stored before the field
    existed) is at its default, as the run was."""
    default = RunConfig().to_dict()

    def get(r: dict, k: str) -> Any:
        return cfg(r, k, default.get(k, "-"))

    keys = sorted({k for r in runs for k in r.get("config", {})} - _NOT_VARIANT)
    varying = [k for k in keys if len({json.dumps(get(r, k)) for r in runs}) > 1]
    return lambda r: ", ".join(f"{k} {get(r, k)}" for k in varying)


RTF_MODES = ("direct", "lockstep", "realtime", "realtime-1x")


def rtf_modes(rows: list[dict]) -> list[str]:
    found = list(dict.fromkeys(r["mode"] for r in rows))
    return [m for m in RTF_MODES if m in found] + [m for m in found if m not in RTF_MODES]
