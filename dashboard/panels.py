"""The dashboard's panel texts: pure functions, a snapshot of the bus in, markdown out.

The run line, the robot and PFDDR tables, the operator's queue and the world's answers to
operator commands, and what the operator controls show (:class:`PanelState`). Nothing here
touches viser or zenoh: :mod:`dashboard.app` sets the texts on the page.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from dashboard.bus import Snapshot
from dashboard.layout import DC_SEP
from dashboard.operator import PanelState
from dashboard.plots import believed_dc
from twin.protocol.config import RunConfig

if TYPE_CHECKING:
    from dashboard.scene import SwarmScene

LATE_S = 0.5  # an agent silent this long (it sends at 10 Hz) is late


def _robot_truth(snap: Snapshot) -> dict[int, dict]:
    if snap.world is None:
        return {}
    return {int(r.get("id", 0)): r for r in snap.world.robots if isinstance(r, dict)}


def _live_config(snap: Snapshot) -> dict:
    """The run's configuration as the world has it now (speed, seed, maintenance change)."""
    return snap.run.config if snap.run is not None and isinstance(snap.run.config, dict) else {}


def panel_state(snap: Snapshot, waiting: set[int]) -> PanelState:
    """What the operator controls show, from the latest RunInfo and agent states."""
    run, live = snap.run, _live_config(snap)
    flags = {r: tuple(snap.agents[r].flags) for r in waiting if r in snap.agents}
    return PanelState(
        waiting=frozenset(waiting),
        recalled=frozenset(run.recalled) if run is not None else frozenset(),
        demo=bool(run.demo) if run is not None else False,
        auto=live.get("maintenance") == "auto",
        paused=run is not None and run.status == "paused",
        flags=flags,
    )


def run_text(snap: Snapshot, config: RunConfig, scene: SwarmScene | None = None) -> str:
    """Status, clock and the swarm's running totals."""
    status = snap.run.status if snap.run is not None else "?"
    live = {**config.to_dict(), **_live_config(snap)}
    demo = " · **demo mode**" if snap.run is not None and snap.run.demo else ""
    speed = f"{float(live['speed']):g}×"
    if live.get("clock") == "realtime" and snap.achieved_speed is not None:
        speed += f" asked, {snap.achieved_speed:.1f}× reached"  # a busy machine falls behind
    lines = [
        f"**{status}** · run `{config.run_id}` · {live['scenario']} · seed {live['seed']} · "
        f"{speed} · maintenance {live['maintenance']}{demo}"
    ]
    if snap.world is not None:
        m = snap.world.metrics
        left = f" · remaining {scene.remaining} of {scene.total_blocks}" if scene else ""
        lines.append(
            f"t = {snap.world.t:.1f} s · blocks {m.get('blocks_excavated', 0)}{left} · "
            f"power {float(m.get('power_consumed_pct', 0.0)):.1f} % · "
            f"depleted {m.get('robots_depleted', 0)} · detections {m.get('detections', 0)}"
        )
    return "\n\n".join(lines)


def robot_table(snap: Snapshot, n: int, threshold_dc: float = 0.15) -> str:
    """One row per robot: the agent's view (state, hops to the beacon or lost, flags, the dc
    PFDDR's medians imply) beside the world's (battery, true dc; motor: the worse wheel)."""
    truth = _robot_truth(snap)
    running = snap.run is None or snap.run.status == "running"  # (paused: nobody is late)
    rows = [
        "| R | state | batt | load | hops | flags | true dc | PFDDR dc |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in range(1, n + 1):
        a, w = snap.agents.get(r), truth.get(r, {})
        raw = w.get("dc")
        dc = raw if isinstance(raw, dict) else {}
        true = [float(dc.get("sensor", 0.0)),
                max(float(dc.get("motor_left", 0.0)), float(dc.get("motor_right", 0.0))),
                float(dc.get("excavation", 0.0))]  # fmt: skip
        dcs = DC_SEP.join(f"{v:.2f}" for v in true)
        battery = float(w.get("battery", a.battery if a else 0.0))
        alive = bool(w.get("alive", True))
        # the world's word on its agent: one lost (killed, frozen, cut off) is not "normal"
        responsive = bool(w.get("responsive", True))
        if a is None:
            rows.append(f"| {r} | (no agent) | {battery:.0%} | | | | {dcs} | |")
            continue
        state = a.state
        age = snap.agent_age_s.get(r, 0.0)
        if not alive:
            state = "**dead**"
        elif not responsive:
            state = f"**agent lost** (last: {a.state}, {age:.0f} s ago)"
        elif age > LATE_S and running:
            state = f"**late** {age:.1f} s (last: {a.state})"  # alive, but not keeping up
        flags = ", ".join(a.flags) or "–"  # (a space: a narrow column wraps)
        believed = DC_SEP.join(
            f"{believed_dc(a, s, threshold_dc):.2f}" for s in ("sensor", "motor", "excavation")
        ) if a.pfddr else "off"  # fmt: skip
        hops = str(a.hops) if a.localised else "**lost**"
        rows.append(
            f"| {r} | {state} | {battery:.0%} | {a.payload:.2f} | {hops} | {flags} | {dcs} | "
            f"{believed} |"
        )
    return "\n".join(rows)


def pfddr_table(snap: Snapshot, n: int) -> str:
    """Each detection array's median against its threshold (bold: over the threshold)."""
    rows = []
    for r in range(1, n + 1):
        a = snap.agents.get(r)
        if a is None:
            continue
        if not a.pfddr:
            rows.append(f"**R{r}**: PFDDR off")
            continue
        cells = []
        for name in sorted(a.thresholds):
            med, thr = a.medians.get(name), a.thresholds[name]
            if med is None:
                cells.append(f"{name} –/{thr:.3g}")
            else:
                text = f"{name} {med:.3g}/{thr:.3g}"
                cells.append(f"**{text}**" if med > thr else text)
        rows.append(f"**R{r}**: " + " · ".join(cells))
    return "\n\n".join(rows) or "no agent state yet"


def waiting_robots(snap: Snapshot) -> set[int]:
    """Robots parked in the zone waiting for the operator (ground truth)."""
    return {r for r, w in _robot_truth(snap).items() if w.get("waiting_operator")}


def queue_text(snap: Snapshot, waiting: set[int]) -> str:
    """The operator's queue: who waits, with what flagged."""
    if not waiting:
        return "no robot waiting"
    lines = []
    for r in sorted(waiting):
        a = snap.agents.get(r)
        flags = ", ".join(a.flags) if a is not None and a.flags else "?"
        lines.append(f"- robot {r} waits: flagged {flags}")
    return "\n".join(lines)


def replies_text(snap: Snapshot, count: int = 6) -> str:
    """The world's answers to the newest operator commands (of any operator), newest first."""
    lines = [
        f"- {what}: {'ok' if c.ok else '**refused**'}: {c.reason}"
        for what, c in reversed(snap.commands[-count:])
    ]
    return "operator commands:\n\n" + "\n".join(lines) if lines else ""
