"""How each of the paper's claims is judged: the headline experiments' groups, the tolerances
(docs/model.md, section 5, gives each its reason) and one check per claim.

Pure: a check takes a :class:`twin.experiments.measure.Measure` of the grouped results and
returns whether the claim holds and the figure it stands on, or raises
:class:`twin.experiments.measure.Unmeasured`. The table of claims that uses them is
``twin.experiments.claims``.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

from twin.experiments.measure import Claim, Judge, Measure, Unmeasured, _mean

MOTOR_1 = "motor (1 faulty), no PFDDR"

GROUPS: list[tuple[str, dict[str, Any]]] = [
    ("ideal", dict(scenario="ideal", faulty=0, pfddr=False)),
    ("motor, no PFDDR", dict(scenario="motor", faulty=5, pfddr=False)),
    ("motor, PFDDR", dict(scenario="motor", faulty=5, pfddr=True)),
    # "Every robot with unaddressed motor degradation eventually reaches this state": judged
    # where no other stopped robot can block the faulty one (docs/model.md, section 5)
    (MOTOR_1, dict(scenario="motor", faulty=1, pfddr=False)),
    ("excavation, no PFDDR", dict(scenario="excavation", faulty=5, pfddr=False)),
    ("excavation, PFDDR", dict(scenario="excavation", faulty=5, pfddr=True)),
    ("sensor, no PFDDR", dict(scenario="sensor", faulty=5, pfddr=False)),
    ("sensor, PFDDR", dict(scenario="sensor", faulty=5, pfddr=True)),
    ("combined, no PFDDR", dict(scenario="combined", faulty=0, pfddr=False)),
    ("combined, PFDDR", dict(scenario="combined", faulty=0, pfddr=True)),
]

# The tolerances; docs/model.md, section 5, gives each its reason.
#: "largely the same", "not much impact", "slight": within 15 % (one robot of five is 20 %;
#: two 10-run means of the ideal control differ by up to 11 % at 2 sigma). Beyond it, a change
#: is "substantial", "significant", "far more".
SAME = 0.15
#: "far closer to the ideal conditions control" / "a comparable rate": at least 80 % of ideal
#: (at most one robot's share short) ...
CLOSE_TO_IDEAL = 0.80
#: ... and PFDDR closes at least half the gap between the unprotected swarm and ideal.
FAR_CLOSER = 0.5
#: "almost twice as high as our ideal conditions control": 1.9 x ideal, within SAME.
ALMOST_TWICE = (1.6, 2.2)
#: "dc_S = 0.16 on average": the mean within 0.03.
SENSOR_DC, SENSOR_DC_TOL = 0.16, 0.03
#: "Motor faults tend to be detected whilst dc_{l,r} < 0.3": the median below 0.3 ...
MOTOR_DC = 0.3
#: ... "but occasionally at much higher values": one above 0.4, judged from 30 detections on.
MOTOR_HIGH_DC, MOTOR_HIGH_MIN = 0.4, 30
#: "typically occurs at dc_E > 0.4": the median above 0.4.
EXCAVATION_DC = 0.4
#: "Across all 10 experimental replicates ... is 9": 9 of 50 robot-runs; ours must not differ
#: from it at the 5 % level (two-sided Fisher exact test).
PAPER_DEPLETED, PAPER_ROBOT_RUNS, ALPHA = 9, 50, 0.05
#: "excavated tunnel depth only ever reaching a maximum 1.6m": 8 blocks of 0.2 m, no allowance.
MAX_DEPTH_M = 1.6
#: "only needs to replenish its power once in 15 minutes": a mean that rounds to one.
RECHARGES = (0.5, 1.5)
#: the paper's run length (15 simulated minutes)
RUN_S = 900.0
_EPS = 1e-9


def fmt(what: str, x: float) -> str:
    return f"{x:.0f}%" if what == "power" else f"{x:.1f}"


def ratio(
    label: str,
    what: str,
    name: str,
    ref: str,
    lo: float | None,
    hi: float | None,
    ref_label: str | None = None,
) -> Claim:
    """Blocks or power of group ``name`` over group ``ref``, within [lo, hi] (None: open)."""
    ref_label = ref_label or ref

    def judge(m: Measure) -> tuple[bool, str]:
        get = m.blocks if what == "blocks" else m.power
        a, b = get(name), get(ref)
        x = a / b
        ok = (lo is None or x >= lo - _EPS) and (hi is None or x <= hi + _EPS)
        return ok, f"{what} {fmt(what, a)} vs {fmt(what, b)} (x{x:.2f})"

    tol = (
        f"{lo:.2f}-{hi:.2f}"
        if lo is not None and hi is not None
        else f">= {lo:.2f}"
        if lo is not None
        else f"<= {hi:.2f}"
    )
    return Claim(label, f"{tol} x {ref_label} {what}", judge)


def none_depleted(names: list[str]) -> Judge:
    def judge(m: Measure) -> tuple[bool, str]:
        got = {n: sum(r["robots_depleted"] for r in m.g[n]) for n in names if m.g.get(n)}
        if not got:
            raise Unmeasured("no runs of " + ", ".join(names))
        return all(v == 0 for v in got.values()), ", ".join(f"{n}: {v}" for n, v in got.items())

    return judge


def hurts_least_blocks(m: Measure) -> tuple[bool, str]:
    s, mo, ex = (m.blocks(f"{k}, no PFDDR") for k in ("sensor", "motor", "excavation"))
    return s >= max(mo, ex), f"blocks sensor {s:.1f}, motor {mo:.1f}, excavation {ex:.1f}"


def hurts_least_power(m: Measure) -> tuple[bool, str]:
    i = m.power("ideal")
    dev = {k: m.power(f"{k}, no PFDDR") / i - 1 for k in ("sensor", "motor", "excavation")}
    ok = abs(dev["sensor"]) <= min(abs(dev["motor"]), abs(dev["excavation"]))
    return ok, "power vs ideal " + ", ".join(f"{k} {100 * v:+.0f}%" for k, v in dev.items())


def loses_localisation(m: Measure) -> tuple[bool, str]:
    runs = m.runs("sensor, no PFDDR")
    lost = [all(rb["time_unlocalised_s"] > 0 for rb in r["robots"]) for r in runs]
    frac = _mean([rb["time_unlocalised_s"] / r["sim_time_s"] for r in runs for rb in r["robots"]])
    return all(lost), (
        f"every robot unlocalised in {sum(lost)} of {len(runs)} runs "
        f"({100 * frac:.1f}% of the time per robot)"
    )


def sole_faulty_dies(m: Measure) -> tuple[bool, str]:
    runs = m.runs(MOTOR_1)
    died = [
        all(rb["depleted"] for rb in r["robots"] if rb["id"] <= r["config"]["faulty"]) for r in runs
    ]
    fig = f"the faulty robot depleted in {sum(died)} of {len(runs)} runs"
    if m.g.get("motor, no PFDDR"):  # shown, not judged (docs/model.md, section 5)
        five = m.g["motor, no PFDDR"]
        fig += (
            f" (5 faulty: {sum(r['robots_depleted'] for r in five)} of "
            f"{sum(min(r['config']['faulty'], len(r['robots'])) for r in five)} depleted)"
        )
    return all(died), fig


def motor_power(m: Measure) -> tuple[bool, str]:
    i = m.power("ideal")
    got = {n: m.power(n) for n in ("motor, no PFDDR", MOTOR_1) if m.g.get(n)}
    if not got:
        raise Unmeasured("no runs of motor, no PFDDR")
    fig = ", ".join(f"{n} {p:.0f}% (x{p / i:.2f})" for n, p in got.items())
    return all(abs(p / i - 1) <= SAME + _EPS for p in got.values()), f"{fig} vs ideal {i:.0f}%"


def sensor_slightly_fewer(m: Measure) -> tuple[bool, str]:
    on, off = m.blocks("sensor, PFDDR"), m.blocks("sensor, no PFDDR")
    x = on / off
    return 1 - SAME - _EPS <= x < 1, f"blocks {on:.1f} vs {off:.1f} (x{x:.2f})"


def fisher_p(a: int, n: int, b: int, k: int) -> float:
    """Two-sided Fisher exact test: ``a`` of ``n`` against ``b`` of ``k``."""
    total, hits = n + k, a + b
    lo, hi = max(0, hits - k), min(n, hits)

    def pmf(x: int) -> float:
        return math.comb(n, x) * math.comb(k, hits - x) / math.comb(total, hits)

    p0 = pmf(a)
    return min(1.0, sum(pmf(x) for x in range(lo, hi + 1) if pmf(x) <= p0 * (1 + 1e-7)))


def depleted_interval(robot_runs: int) -> tuple[int, int]:
    """The counts of depleted robots in ``robot_runs`` robot-runs consistent with the paper's
    9 of 50 (Fisher exact test, two-sided, at ALPHA)."""
    ok = [
        d
        for d in range(robot_runs + 1)
        if fisher_p(d, robot_runs, PAPER_DEPLETED, PAPER_ROBOT_RUNS) >= ALPHA
    ]
    return ok[0], ok[-1]


def nine_in_ten(m: Measure) -> tuple[bool, str]:
    runs = m.runs("combined, no PFDDR")
    d, rr = m.depleted("combined, no PFDDR"), sum(len(r["robots"]) for r in runs)
    lo, hi = depleted_interval(rr)
    return (
        lo <= d <= hi,
        f"{d} depleted in {len(runs)} runs ({rr} robot-runs; {lo}-{hi} consistent with 9 of 50)",
    )


def far_closer(m: Measure) -> tuple[bool, str]:
    i, on, off = m.blocks("ideal"), m.blocks("combined, PFDDR"), m.blocks("combined, no PFDDR")
    fig = f"blocks ideal {i:.1f}, PFDDR {on:.1f}, none {off:.1f}"
    if i - off > 0:
        fig += f": PFDDR closes {100 * (on - off) / (i - off):.0f}% of the gap"
    return i - on <= FAR_CLOSER * (i - off) + _EPS, fig


def sensor_dc(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("sensor")
    return abs(
        _mean(xs) - SENSOR_DC
    ) <= SENSOR_DC_TOL + _EPS, f"mean {_mean(xs):.3f} over {len(xs)}"


def motor_median(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("motor")
    med = statistics.median(xs)
    return med < MOTOR_DC, f"median {med:.3f} over {len(xs)}"


def motor_high(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("motor")
    if len(xs) < MOTOR_HIGH_MIN:
        raise Unmeasured(f"{len(xs)} motor detections, fewer than {MOTOR_HIGH_MIN}")
    high = sum(x > MOTOR_HIGH_DC for x in xs)
    return high >= 1, f"{high} of {len(xs)} above {MOTOR_HIGH_DC} (max {max(xs):.2f})"


def excavation_median(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("excavation")
    med = statistics.median(xs)
    return med > EXCAVATION_DC, f"median {med:.3f} over {len(xs)}"


def depth(m: Measure) -> tuple[bool, str]:
    runs = [r for r in m.all_runs() if r["sim_time_s"] <= RUN_S + _EPS]
    have = [r for r in runs if r.get("tunnel_max_depth_m") is not None]
    if not have:
        raise Unmeasured("no run of 15 min or less records tunnel_max_depth_m")
    deep = sum(r["tunnel_max_depth_m"] > MAX_DEPTH_M + _EPS for r in have)
    fig = (
        f"deepest {max(r['tunnel_max_depth_m'] for r in have):.2f} m; {deep} of "
        f"{len(have)} runs deeper than {MAX_DEPTH_M} m"
    )
    if len(have) < len(runs):
        fig += f" ({len(runs) - len(have)} runs without the field)"
    return deep == 0, fig


def recharges(m: Measure) -> tuple[bool, str]:
    runs = [r for r in m.runs("ideal") if r["sim_time_s"] >= RUN_S - _EPS]
    if not runs:
        raise Unmeasured("no ideal run of 15 min or more")
    per15 = _mean([rb["recharges"] * RUN_S / r["sim_time_s"] for r in runs for rb in r["robots"]])
    return RECHARGES[0] <= per15 < RECHARGES[
        1
    ], f"{per15:.2f} per robot per 15 min over {len(runs)} runs"


def ideal_quiet(m: Measure) -> tuple[bool, str]:
    n = sum(len(r["detections"]) for r in m.runs("ideal"))
    return n == 0, f"{n} flags in ideal runs"


def no_deadlocks(m: Measure) -> tuple[bool, str]:
    runs = m.all_runs()
    have = [r for r in runs if r.get("deadlocks") is not None]
    if not have:
        raise Unmeasured("no run records deadlocks")
    bad = sum(r["deadlocks"] != 0 for r in have)
    stuck = sum(float(r.get("deadlocked_s") or 0.0) for r in have)
    fig = f"{bad} of {len(have)} runs deadlocked ({stuck:.0f} s in all)"
    immobile = [r for r in have if r.get("immobile_stalls")]
    if immobile:  # the paper's motor failure, counted apart (twin.world.stalls)
        fig += (
            f"; apart from them, {len(immobile)} runs with robots that could not move "
            f"({sum(float(r.get('immobile_stalled_s') or 0.0) for r in immobile):.0f} s)"
        )
    stranded = [r for r in have if r.get("stranded")]
    if stranded:  # waiting in the corridor for a person: barred, or trapped among dead robots
        fig += (
            f"; {len(stranded)} runs with robots stranded in the corridor for a person "
            f"({sum(float(r.get('stranded_s') or 0.0) for r in stranded):.0f} robot-s)"
        )
    if len(have) < len(runs):
        fig += f"; {len(runs) - len(have)} runs without the field"
    return bad == 0, fig
