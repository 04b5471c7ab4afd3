"""The paper's claims, each judged against a numeric tolerance (docs/model.md, section 5).

Pure: results dicts sorted into the headline experiments (:data:`GROUPS`) in, one verdict per
claim out. A claim whose runs are missing, or whose results field no run carries, is not
measured (:class:`Unmeasured`), never "yes". ``twin.experiments.outcomes`` runs the experiments
and prints the verdicts; every tolerance below is written down with its reason in docs/model.md,
section 5.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

from twin.experiments.measure import Claim, Judge, Measure, Unmeasured, Verdict, _mean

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


def _fmt(what: str, x: float) -> str:
    return f"{x:.0f}%" if what == "power" else f"{x:.1f}"


def _ratio(label: str, what: str, name: str, ref: str, lo: float | None, hi: float | None,
           ref_label: str | None = None) -> Claim:
    """Blocks or power of group ``name`` over group ``ref``, within [lo, hi] (None: open)."""
    ref_label = ref_label or ref

    def judge(m: Measure) -> tuple[bool, str]:
        get = m.blocks if what == "blocks" else m.power
        a, b = get(name), get(ref)
        x = a / b
        ok = (lo is None or x >= lo - _EPS) and (hi is None or x <= hi + _EPS)
        return ok, f"{what} {_fmt(what, a)} vs {_fmt(what, b)} (x{x:.2f})"

    tol = (f"{lo:.2f}-{hi:.2f}" if lo is not None and hi is not None
           else f">= {lo:.2f}" if lo is not None else f"<= {hi:.2f}")
    return Claim(label, f"{tol} x {ref_label} {what}", judge)


def _none_depleted(names: list[str]) -> Judge:
    def judge(m: Measure) -> tuple[bool, str]:
        got = {n: sum(r["robots_depleted"] for r in m.g[n]) for n in names if m.g.get(n)}
        if not got:
            raise Unmeasured("no runs of " + ", ".join(names))
        return all(v == 0 for v in got.values()), ", ".join(f"{n}: {v}" for n, v in got.items())
    return judge


def _hurts_least_blocks(m: Measure) -> tuple[bool, str]:
    s, mo, ex = (m.blocks(f"{k}, no PFDDR") for k in ("sensor", "motor", "excavation"))
    return s >= max(mo, ex), f"blocks sensor {s:.1f}, motor {mo:.1f}, excavation {ex:.1f}"


def _hurts_least_power(m: Measure) -> tuple[bool, str]:
    i = m.power("ideal")
    dev = {k: m.power(f"{k}, no PFDDR") / i - 1 for k in ("sensor", "motor", "excavation")}
    ok = abs(dev["sensor"]) <= min(abs(dev["motor"]), abs(dev["excavation"]))
    return ok, "power vs ideal " + ", ".join(f"{k} {100 * v:+.0f}%" for k, v in dev.items())


def _loses_localisation(m: Measure) -> tuple[bool, str]:
    runs = m.runs("sensor, no PFDDR")
    lost = [all(rb["time_unlocalised_s"] > 0 for rb in r["robots"]) for r in runs]
    frac = _mean([rb["time_unlocalised_s"] / r["sim_time_s"] for r in runs for rb in r["robots"]])
    return all(lost), (f"every robot unlocalised in {sum(lost)} of {len(runs)} runs "
                       f"({100 * frac:.1f}% of the time per robot)")


def _sole_faulty_dies(m: Measure) -> tuple[bool, str]:
    runs = m.runs(MOTOR_1)
    died = [all(rb["depleted"] for rb in r["robots"] if rb["id"] <= r["config"]["faulty"])
            for r in runs]
    fig = f"the faulty robot depleted in {sum(died)} of {len(runs)} runs"
    if m.g.get("motor, no PFDDR"):  # shown, not judged (docs/model.md, section 5)
        five = m.g["motor, no PFDDR"]
        fig += (f" (5 faulty: {sum(r['robots_depleted'] for r in five)} of "
                f"{sum(min(r['config']['faulty'], len(r['robots'])) for r in five)} depleted)")
    return all(died), fig


def _motor_power(m: Measure) -> tuple[bool, str]:
    i = m.power("ideal")
    got = {n: m.power(n) for n in ("motor, no PFDDR", MOTOR_1) if m.g.get(n)}
    if not got:
        raise Unmeasured("no runs of motor, no PFDDR")
    fig = ", ".join(f"{n} {p:.0f}% (x{p / i:.2f})" for n, p in got.items())
    return all(abs(p / i - 1) <= SAME + _EPS for p in got.values()), f"{fig} vs ideal {i:.0f}%"


def _sensor_slightly_fewer(m: Measure) -> tuple[bool, str]:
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
    ok = [d for d in range(robot_runs + 1)
          if fisher_p(d, robot_runs, PAPER_DEPLETED, PAPER_ROBOT_RUNS) >= ALPHA]
    return ok[0], ok[-1]


def _nine_in_ten(m: Measure) -> tuple[bool, str]:
    runs = m.runs("combined, no PFDDR")
    d, rr = m.depleted("combined, no PFDDR"), sum(len(r["robots"]) for r in runs)
    lo, hi = depleted_interval(rr)
    return lo <= d <= hi, f"{d} depleted in {len(runs)} runs ({rr} robot-runs; {lo}-{hi} " \
                          f"consistent with 9 of 50)"


def _far_closer(m: Measure) -> tuple[bool, str]:
    i, on, off = m.blocks("ideal"), m.blocks("combined, PFDDR"), m.blocks("combined, no PFDDR")
    fig = f"blocks ideal {i:.1f}, PFDDR {on:.1f}, none {off:.1f}"
    if i - off > 0:
        fig += f": PFDDR closes {100 * (on - off) / (i - off):.0f}% of the gap"
    return i - on <= FAR_CLOSER * (i - off) + _EPS, fig


def _sensor_dc(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("sensor")
    return abs(_mean(xs) - SENSOR_DC) <= SENSOR_DC_TOL + _EPS, \
        f"mean {_mean(xs):.3f} over {len(xs)}"


def _motor_median(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("motor")
    med = statistics.median(xs)
    return med < MOTOR_DC, f"median {med:.3f} over {len(xs)}"


def _motor_high(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("motor")
    if len(xs) < MOTOR_HIGH_MIN:
        raise Unmeasured(f"{len(xs)} motor detections, fewer than {MOTOR_HIGH_MIN}")
    high = sum(x > MOTOR_HIGH_DC for x in xs)
    return high >= 1, f"{high} of {len(xs)} above {MOTOR_HIGH_DC} (max {max(xs):.2f})"


def _excavation_median(m: Measure) -> tuple[bool, str]:
    xs = m.dcs("excavation")
    med = statistics.median(xs)
    return med > EXCAVATION_DC, f"median {med:.3f} over {len(xs)}"


def _depth(m: Measure) -> tuple[bool, str]:
    runs = [r for r in m.all_runs() if r["sim_time_s"] <= RUN_S + _EPS]
    have = [r for r in runs if r.get("tunnel_max_depth_m") is not None]
    if not have:
        raise Unmeasured("no run of 15 min or less records tunnel_max_depth_m")
    deep = sum(r["tunnel_max_depth_m"] > MAX_DEPTH_M + _EPS for r in have)
    fig = (f"deepest {max(r['tunnel_max_depth_m'] for r in have):.2f} m; {deep} of "
           f"{len(have)} runs deeper than {MAX_DEPTH_M} m")
    if len(have) < len(runs):
        fig += f" ({len(runs) - len(have)} runs without the field)"
    return deep == 0, fig


def _recharges(m: Measure) -> tuple[bool, str]:
    runs = [r for r in m.runs("ideal") if r["sim_time_s"] >= RUN_S - _EPS]
    if not runs:
        raise Unmeasured("no ideal run of 15 min or more")
    per15 = _mean([rb["recharges"] * RUN_S / r["sim_time_s"] for r in runs for rb in r["robots"]])
    return RECHARGES[0] <= per15 < RECHARGES[1], \
        f"{per15:.2f} per robot per 15 min over {len(runs)} runs"


def _ideal_quiet(m: Measure) -> tuple[bool, str]:
    n = sum(len(r["detections"]) for r in m.runs("ideal"))
    return n == 0, f"{n} flags in ideal runs"


def _no_deadlocks(m: Measure) -> tuple[bool, str]:
    runs = m.all_runs()
    have = [r for r in runs if r.get("deadlocks") is not None]
    if not have:
        raise Unmeasured("no run records deadlocks")
    bad = sum(r["deadlocks"] != 0 for r in have)
    stuck = sum(float(r.get("deadlocked_s") or 0.0) for r in have)
    fig = f"{bad} of {len(have)} runs deadlocked ({stuck:.0f} s in all)"
    immobile = [r for r in have if r.get("immobile_stalls")]
    if immobile:  # the paper's motor failure, counted apart (twin.world.stalls)
        fig += (f"; apart from them, {len(immobile)} runs with robots that could not move "
                f"({sum(float(r.get('immobile_stalled_s') or 0.0) for r in immobile):.0f} s)")
    stranded = [r for r in have if r.get("stranded")]
    if stranded:  # waiting in the corridor for a person: barred, or trapped among dead robots
        fig += (f"; {len(stranded)} runs with robots stranded in the corridor for a person "
                f"({sum(float(r.get('stranded_s') or 0.0) for r in stranded):.0f} robot-s)")
    if len(have) < len(runs):
        fig += f"; {len(runs) - len(have)} runs without the field"
    return bad == 0, fig


def paper_claims() -> list[tuple[str, list[Claim]]]:
    """Each outcome the paper reports (MODEL_NOTES' wording where it has one) and its claims."""
    same = f"within {100 * SAME:.0f}%"
    pf = [n for n, _ in GROUPS if n.endswith(", PFDDR")]
    return [
        ("Sensor degradation hurts least; with all 5 robots affected the swarm loses "
         "localisation.",
         [Claim("fewest blocks lost", "sensor >= motor and >= excavation blocks (no PFDDR)",
                _hurts_least_blocks),
          Claim("least power change", "sensor's power change from ideal <= motor's, "
                "excavation's",
                _hurts_least_power),
          Claim("loses localisation", "every robot unlocalised > 0 s in every run",
                _loses_localisation)]),
        ("Excavation degradation cuts blocks and raises power; such robots still get home "
         "(30% rule).",
         [_ratio("excavation cuts blocks", "blocks", "excavation, no PFDDR", "ideal", None,
                 1 - SAME),
          _ratio("excavation raises power", "power", "excavation, no PFDDR", "ideal", 1 + SAME,
                 None),
          Claim("get home", "0 depleted in every run", _none_depleted(["excavation, no PFDDR"]))]),
        ("Motor degradation cuts blocks; every robot left with it eventually cannot move and "
         "dies in the tunnel.",
         [_ratio("motor cuts blocks", "blocks", "motor, no PFDDR", "ideal", None, 1 - SAME),
          Claim("the only faulty robot dies", "1 faulty: depleted in every run",
                _sole_faulty_dies)]),
        ("With PFDDR: motor and excavation cases excavate far more than without; sensor case "
         "slightly fewer.",
         [_ratio("motor more", "blocks", "motor, PFDDR", "motor, no PFDDR", 1 + SAME, None,
                 "no PFDDR"),
          _ratio("excavation more", "blocks", "excavation, PFDDR", "excavation, no PFDDR",
                 1 + SAME, None, "no PFDDR"),
          Claim("sensor slightly fewer", f"{1 - SAME:.2f}-1 (exclusive) x no PFDDR blocks",
                _sensor_slightly_fewer)]),
        ("(Paper, isolation) Motor degradation has little impact on the total power consumed; "
         "with PFDDR the swarm consumes largely the same power as without.",
         [Claim("motor power near ideal", f"{same} of ideal power (1 and 5 faulty)",
                _motor_power)]
         + [_ratio(f"{k} power same with PFDDR", "power", f"{k}, PFDDR", f"{k}, no PFDDR",
                   1 - SAME, 1 + SAME, "no PFDDR") for k in ("motor", "excavation", "sensor")]),
        ("Combination, 10 replicates: 9 robots depleted in total without PFDDR, 0 with; blocks "
         "with PFDDR close to the ideal control; power with PFDDR well above ideal (almost "
         "twice).",
         [Claim("without PFDDR 9 in 10 runs", f"Fisher exact vs 9 of 50 robot-runs, p >= "
                f"{ALPHA}", _nine_in_ten),
          Claim("0 with PFDDR", "0 depleted in every run", _none_depleted(["combined, PFDDR"])),
          _ratio("PFDDR close to ideal", "blocks", "combined, PFDDR", "ideal", CLOSE_TO_IDEAL,
                 None),
          Claim("PFDDR far closer", f"closes >= {100 * FAR_CLOSER:.0f}% of the no-PFDDR gap to "
                "ideal blocks", _far_closer),
          _ratio("power almost twice ideal", "power", "combined, PFDDR", "ideal", *ALMOST_TWICE),
          _ratio("power above no PFDDR", "power", "combined, PFDDR", "combined, no PFDDR",
                 1 + SAME, None, "no PFDDR")]),
        ("Detection: sensor faults at dc_s ≈ 0.16 on average; motor mostly below 0.3; excavation "
         "usually above 0.4 (too late — the paper's own stated weakness).",
         [Claim("sensor ≈ 0.16", f"mean {SENSOR_DC} ± {SENSOR_DC_TOL} (combined, PFDDR)",
                _sensor_dc),
          Claim("motor mostly < 0.3", f"median < {MOTOR_DC}", _motor_median),
          Claim("motor occasionally much higher", f">= 1 above {MOTOR_HIGH_DC} (from "
                f"{MOTOR_HIGH_MIN} detections)", _motor_high),
          Claim("excavation > 0.4", f"median > {EXCAVATION_DC}", _excavation_median)]),
        ("Tunnel depth in 15 minutes never more than 1.6 m; an ideal robot recharges about once "
         "in 15 minutes.",
         [Claim("depth", f"tunnel_max_depth_m <= {MAX_DEPTH_M} m in every run <= 15 min",
                _depth),
          Claim("recharges", f"{RECHARGES[0]} <= mean per ideal robot per 15 min < "
                f"{RECHARGES[1]}", _recharges)]),
        ("(Thresholds) Ideal runs raise no fault; with PFDDR no robot is ever depleted.",
         [Claim("ideal quiet", "0 detections", _ideal_quiet),
          Claim("PFDDR loses none", "0 depleted in every PFDDR run", _none_depleted(pf))]),
        ("(Twin) No run deadlocks.",
         [Claim("no deadlocks", "deadlocks == 0 in every run", _no_deadlocks)]),
    ]


def judge(groups: dict[str, list[dict]]) -> list[tuple[str, list[Verdict]]]:
    """Every claim of :func:`paper_claims` judged on ``groups`` (name -> results dicts)."""
    m = Measure(groups)
    out = []
    for statement, claims in paper_claims():
        verdicts = []
        for c in claims:
            try:
                ok, fig = c.judge(m)
            except (Unmeasured, ZeroDivisionError) as e:
                why = str(e) if isinstance(e, Unmeasured) else "a zero reference"
                verdicts.append(Verdict(c.label, c.tolerance, None, f"not measured ({why})"))
                continue
            verdicts.append(Verdict(c.label, c.tolerance, bool(ok), fig))
        out.append((statement, verdicts))
    return out
