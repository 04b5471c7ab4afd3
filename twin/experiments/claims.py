"""The paper's claims, each judged against a numeric tolerance (docs/model.md, section 5).

Pure: results dicts sorted into the headline experiments (:data:`GROUPS`) in, one verdict per
claim out. A claim whose runs are missing, or whose results field no run carries, is not
measured (:class:`Unmeasured`), never "yes". ``twin.experiments.outcomes`` runs the experiments
and prints the verdicts; every tolerance below is written down with its reason in docs/model.md,
section 5.
"""

from __future__ import annotations

from twin.experiments.claim_checks import (
    ALMOST_TWICE,
    ALPHA,
    CLOSE_TO_IDEAL,
    EXCAVATION_DC,
    FAR_CLOSER,
    GROUPS,
    MAX_DEPTH_M,
    MOTOR_1,
    MOTOR_DC,
    MOTOR_HIGH_DC,
    MOTOR_HIGH_MIN,
    RECHARGES,
    SAME,
    SENSOR_DC,
    SENSOR_DC_TOL,
    depth,
    excavation_median,
    far_closer,
    hurts_least_blocks,
    hurts_least_power,
    ideal_quiet,
    loses_localisation,
    motor_high,
    motor_median,
    motor_power,
    nine_in_ten,
    no_deadlocks,
    none_depleted,
    ratio,
    recharges,
    sensor_dc,
    sensor_slightly_fewer,
    sole_faulty_dies,
)
from twin.experiments.measure import Claim, Measure, Unmeasured, Verdict

__all__ = ["GROUPS", "MOTOR_1", "judge", "paper_claims"]


def paper_claims() -> list[tuple[str, list[Claim]]]:
    """Each outcome the paper reports (MODEL_NOTES' wording where it has one) and its claims."""
    same = f"within {100 * SAME:.0f}%"
    pf = [n for n, _ in GROUPS if n.endswith(", PFDDR")]
    return [
        (
            "Sensor degradation hurts least; with all 5 robots affected the swarm loses "
            "localisation.",
            [
                Claim(
                    "fewest blocks lost",
                    "sensor >= motor and >= excavation blocks (no PFDDR)",
                    hurts_least_blocks,
                ),
                Claim(
                    "least power change",
                    "sensor's power change from ideal <= motor's, excavation's",
                    hurts_least_power,
                ),
                Claim(
                    "loses localisation",
                    "every robot unlocalised > 0 s in every run",
                    loses_localisation,
                ),
            ],
        ),
        (
            "Excavation degradation cuts blocks and raises power; such robots still get home "
            "(30% rule).",
            [
                ratio(
                    "excavation cuts blocks",
                    "blocks",
                    "excavation, no PFDDR",
                    "ideal",
                    None,
                    1 - SAME,
                ),
                ratio(
                    "excavation raises power",
                    "power",
                    "excavation, no PFDDR",
                    "ideal",
                    1 + SAME,
                    None,
                ),
                Claim(
                    "get home", "0 depleted in every run", none_depleted(["excavation, no PFDDR"])
                ),
            ],
        ),
        (
            "Motor degradation cuts blocks; every robot left with it eventually cannot move and "
            "dies in the tunnel.",
            [
                ratio("motor cuts blocks", "blocks", "motor, no PFDDR", "ideal", None, 1 - SAME),
                Claim(
                    "the only faulty robot dies",
                    "1 faulty: depleted in every run",
                    sole_faulty_dies,
                ),
            ],
        ),
        (
            "With PFDDR: motor and excavation cases excavate far more than without; sensor case "
            "slightly fewer.",
            [
                ratio(
                    "motor more",
                    "blocks",
                    "motor, PFDDR",
                    "motor, no PFDDR",
                    1 + SAME,
                    None,
                    "no PFDDR",
                ),
                ratio(
                    "excavation more",
                    "blocks",
                    "excavation, PFDDR",
                    "excavation, no PFDDR",
                    1 + SAME,
                    None,
                    "no PFDDR",
                ),
                Claim(
                    "sensor slightly fewer",
                    f"{1 - SAME:.2f}-1 (exclusive) x no PFDDR blocks",
                    sensor_slightly_fewer,
                ),
            ],
        ),
        (
            "(Paper, isolation) Motor degradation has little impact on the total power consumed; "
            "with PFDDR the swarm consumes largely the same power as without.",
            [
                Claim(
                    "motor power near ideal",
                    f"{same} of ideal power (1 and 5 faulty)",
                    motor_power,
                )
            ]
            + [
                ratio(
                    f"{k} power same with PFDDR",
                    "power",
                    f"{k}, PFDDR",
                    f"{k}, no PFDDR",
                    1 - SAME,
                    1 + SAME,
                    "no PFDDR",
                )
                for k in ("motor", "excavation", "sensor")
            ],
        ),
        (
            "Combination, 10 replicates: 9 robots depleted in total without PFDDR, 0 with; blocks "
            "with PFDDR close to the ideal control; power with PFDDR well above ideal (almost "
            "twice).",
            [
                Claim(
                    "without PFDDR 9 in 10 runs",
                    f"Fisher exact vs 9 of 50 robot-runs, p >= {ALPHA}",
                    nine_in_ten,
                ),
                Claim(
                    "0 with PFDDR", "0 depleted in every run", none_depleted(["combined, PFDDR"])
                ),
                ratio(
                    "PFDDR close to ideal",
                    "blocks",
                    "combined, PFDDR",
                    "ideal",
                    CLOSE_TO_IDEAL,
                    None,
                ),
                Claim(
                    "PFDDR far closer",
                    f"closes >= {100 * FAR_CLOSER:.0f}% of the no-PFDDR gap to ideal blocks",
                    far_closer,
                ),
                ratio(
                    "power almost twice ideal", "power", "combined, PFDDR", "ideal", *ALMOST_TWICE
                ),
                ratio(
                    "power above no PFDDR",
                    "power",
                    "combined, PFDDR",
                    "combined, no PFDDR",
                    1 + SAME,
                    None,
                    "no PFDDR",
                ),
            ],
        ),
        (
            "Detection: sensor faults at dc_s ≈ 0.16 on average; motor mostly below 0.3; "
            "excavation usually above 0.4 (too late — the paper's own stated weakness).",
            [
                Claim(
                    "sensor ≈ 0.16",
                    f"mean {SENSOR_DC} ± {SENSOR_DC_TOL} (combined, PFDDR)",
                    sensor_dc,
                ),
                Claim("motor mostly < 0.3", f"median < {MOTOR_DC}", motor_median),
                Claim(
                    "motor occasionally much higher",
                    f">= 1 above {MOTOR_HIGH_DC} (from {MOTOR_HIGH_MIN} detections)",
                    motor_high,
                ),
                Claim("excavation > 0.4", f"median > {EXCAVATION_DC}", excavation_median),
            ],
        ),
        (
            "Tunnel depth in 15 minutes never more than 1.6 m; an ideal robot recharges about once "
            "in 15 minutes.",
            [
                Claim(
                    "depth", f"tunnel_max_depth_m <= {MAX_DEPTH_M} m in every run <= 15 min", depth
                ),
                Claim(
                    "recharges",
                    f"{RECHARGES[0]} <= mean per ideal robot per 15 min < {RECHARGES[1]}",
                    recharges,
                ),
            ],
        ),
        (
            "(Thresholds) Ideal runs raise no fault; with PFDDR no robot is ever depleted.",
            [
                Claim("ideal quiet", "0 detections", ideal_quiet),
                Claim("PFDDR loses none", "0 depleted in every PFDDR run", none_depleted(pf)),
            ],
        ),
        (
            "(Twin) No run deadlocks.",
            [Claim("no deadlocks", "deadlocks == 0 in every run", no_deadlocks)],
        ),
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
