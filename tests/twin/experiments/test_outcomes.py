"""The paper's claims can fail: each holds on numbers inside its tolerance, fails outside it, and
is "not measured" without runs (twin.experiments.claims, docs/model.md section 5). Synthetic
results only."""

from __future__ import annotations

import copy
import json

import pytest

from twin.experiments import claim_checks, claims, outcomes

N_RUNS = 10


def _run(
    scenario: str,
    faulty: int,
    pfddr: bool,
    blocks: float,
    power: float,
    depleted=0,
    dcs: dict | None = None,
    **extra,
) -> dict:
    robots = [
        {"id": i, "depleted": i <= depleted, "recharges": 1, "time_unlocalised_s": 0.0}
        for i in range(1, 6)
    ]
    det = [{"subsystem": sub, "dc": dc} for sub, xs in (dcs or {}).items() for dc in xs]
    return {
        "config": {"scenario": scenario, "faulty": faulty, "pfddr": pfddr, "robots": 5},
        "sim_time_s": 900.0,
        "blocks_excavated": blocks,
        "power_consumed_pct": power,
        "robots_depleted": depleted,
        "detections": det,
        "robots": robots,
        "tunnel_depth_m": 1.2,
        "tunnel_max_depth_m": 1.6,
        "deadlocks": 0,
        "deadlocked_s": 0.0,
        **extra,
    }


# per run: detections of combined, PFDDR (10 runs: 40 motor, the last well above 0.4)
DCS = {"sensor": [0.14, 0.18], "motor": [0.2, 0.2, 0.25, 0.1], "excavation": [0.45, 0.5, 0.3]}


def paper_like() -> dict[str, list[dict]]:
    """Ten runs per group on which every claim holds, inside its tolerance."""
    spec = {
        "ideal": ("ideal", 0, False, 35.0, 1000.0, 0),
        "motor, no PFDDR": ("motor", 5, False, 20.0, 940.0, 5),
        "motor, PFDDR": ("motor", 5, True, 35.0, 1000.0, 0),
        claims.MOTOR_1: ("motor", 1, False, 30.0, 980.0, 1),
        "excavation, no PFDDR": ("excavation", 5, False, 20.0, 1300.0, 0),
        "excavation, PFDDR": ("excavation", 5, True, 35.0, 1250.0, 0),
        "sensor, no PFDDR": ("sensor", 5, False, 30.0, 1050.0, 0),
        "sensor, PFDDR": ("sensor", 5, True, 28.0, 1000.0, 0),
        "combined, no PFDDR": ("combined", 0, False, 15.0, 1200.0, 0),
        "combined, PFDDR": ("combined", 0, True, 30.0, 1900.0, 0),
    }
    g = {name: [_run(*args) for _ in range(N_RUNS)] for name, args in spec.items()}
    for r in g["sensor, no PFDDR"]:
        for rb in r["robots"]:
            rb["time_unlocalised_s"] = 60.0
    for i, r in enumerate(g["combined, no PFDDR"]):  # 9 depleted in 10 runs, as the paper
        r["robots_depleted"] = 1 if i < 9 else 0
    for r in g["combined, PFDDR"]:
        r["detections"] = [{"subsystem": s, "dc": dc} for s, xs in DCS.items() for dc in xs]
    g["combined, PFDDR"][-1]["detections"][-4]["dc"] = 0.5  # one motor detection "much higher"
    return g


def verdicts(g) -> dict[str, claims.Verdict]:
    return {v.label: v for _, vs in claims.judge(g) for v in vs}


def held(g, label: str) -> bool | None:
    return verdicts(g)[label].held


def _set(name: str, key: str, value):
    def f(g):
        for r in g[name]:
            r[key] = value

    return f


def _robots(name: str, key: str, value):
    def f(g):
        for r in g[name]:
            for rb in r["robots"]:
                rb[key] = value

    return f


def _dcs(subsystem: str, xs: list[float]):
    def f(g):
        for r in g["combined, PFDDR"]:
            r["detections"] = [d for d in r["detections"] if d["subsystem"] != subsystem] + [
                {"subsystem": subsystem, "dc": x} for x in xs
            ]

    return f


def _depleted_total(name: str, total: int):
    def f(g):
        for i, r in enumerate(g[name]):
            r["robots_depleted"] = total // len(g[name]) + (i < total % len(g[name]))

    return f


def test_labels_are_unique_and_every_group_is_an_experiment():
    labels = [c.label for _, cs in claims.paper_claims() for c in cs]
    assert len(labels) == len(set(labels))
    assert all(c.tolerance for _, cs in claims.paper_claims() for c in cs)
    assert claims.MOTOR_1 in dict(outcomes.GROUPS)


def test_every_claim_holds_on_numbers_inside_its_tolerance():
    vs = verdicts(paper_like())
    assert {k: v.held for k, v in vs.items() if v.held is not True} == {}
    assert all(o.status == "yes" for o in outcomes.checks(paper_like()))


def _both(*changes):
    def f(g):
        for change in changes:
            change(g)

    return f


def _recharges(counts: list[int]):
    """The ideal robots' recharges, robot by robot over all runs (50 robots)."""

    def f(g):
        robots = [rb for r in g["ideal"] for rb in r["robots"]]
        assert len(counts) == len(robots)
        for rb, n in zip(robots, counts, strict=True):
            rb["recharges"] = n

    return f


# (claim, a change that keeps it inside its tolerance, a change that takes it outside[, the
# other claims the second change takes outside too])
CASES = [
    (
        "fewest blocks lost",
        _both(
            _set("sensor, no PFDDR", "blocks_excavated", 20.0),
            _set("sensor, PFDDR", "blocks_excavated", 19.0),
        ),
        _both(
            _set("sensor, no PFDDR", "blocks_excavated", 19.9),
            _set("sensor, PFDDR", "blocks_excavated", 19.0),
        ),
    ),
    (
        "least power change",
        _set("sensor, no PFDDR", "power_consumed_pct", 940.0),
        _set("sensor, no PFDDR", "power_consumed_pct", 930.0),
    ),
    (
        "loses localisation",
        _robots("sensor, no PFDDR", "time_unlocalised_s", 0.01),
        lambda g: g["sensor, no PFDDR"][3]["robots"][2].update(time_unlocalised_s=0.0),
    ),
    (
        "excavation cuts blocks",
        _set("excavation, no PFDDR", "blocks_excavated", 29.75),
        _set("excavation, no PFDDR", "blocks_excavated", 29.8),
    ),
    (
        "excavation raises power",
        _set("excavation, no PFDDR", "power_consumed_pct", 1150.0),
        _set("excavation, no PFDDR", "power_consumed_pct", 1140.0),
    ),
    (
        "get home",
        _set("excavation, no PFDDR", "robots_depleted", 0),
        lambda g: g["excavation, no PFDDR"][0].update(robots_depleted=1),
    ),
    (
        "motor cuts blocks",
        _set("motor, no PFDDR", "blocks_excavated", 29.75),
        _set("motor, no PFDDR", "blocks_excavated", 29.8),
    ),
    (
        "the only faulty robot dies",
        lambda g: g[claims.MOTOR_1][0]["robots"][1].update(
            depleted=True
        ),  # another robot dying too does not matter
        lambda g: g[claims.MOTOR_1][4]["robots"][0].update(depleted=False),
    ),
    (
        "motor more",
        _set("motor, PFDDR", "blocks_excavated", 23.0),
        _set("motor, PFDDR", "blocks_excavated", 22.9),
    ),
    (
        "excavation more",
        _set("excavation, PFDDR", "blocks_excavated", 23.0),
        _set("excavation, PFDDR", "blocks_excavated", 22.9),
    ),
    (
        "sensor slightly fewer",
        _set("sensor, PFDDR", "blocks_excavated", 25.5),
        _set("sensor, PFDDR", "blocks_excavated", 25.4),
    ),
    (
        "sensor slightly fewer",
        _set("sensor, PFDDR", "blocks_excavated", 29.9),
        _set("sensor, PFDDR", "blocks_excavated", 30.0),
    ),  # as many is not fewer
    (
        "motor power near ideal",
        _set(claims.MOTOR_1, "power_consumed_pct", 850.0),
        _set(claims.MOTOR_1, "power_consumed_pct", 840.0),
    ),
    (
        "motor power near ideal",
        _set("motor, no PFDDR", "power_consumed_pct", 1150.0),
        _set("motor, no PFDDR", "power_consumed_pct", 1160.0),
    ),
    (
        "motor power same with PFDDR",
        _set("motor, PFDDR", "power_consumed_pct", 1080.0),
        _set("motor, PFDDR", "power_consumed_pct", 1090.0),
    ),
    (
        "excavation power same with PFDDR",
        _set("excavation, PFDDR", "power_consumed_pct", 1110.0),
        _set("excavation, PFDDR", "power_consumed_pct", 1100.0),
    ),
    (
        "sensor power same with PFDDR",
        _set("sensor, PFDDR", "power_consumed_pct", 1200.0),
        _set("sensor, PFDDR", "power_consumed_pct", 1210.0),
    ),
    (
        "without PFDDR 9 in 10 runs",
        _depleted_total("combined, no PFDDR", 18),
        _depleted_total("combined, no PFDDR", 19),
    ),
    (
        "without PFDDR 9 in 10 runs",
        _depleted_total("combined, no PFDDR", 2),
        _depleted_total("combined, no PFDDR", 1),
    ),
    (
        "0 with PFDDR",
        _set("combined, PFDDR", "robots_depleted", 0),
        lambda g: g["combined, PFDDR"][9].update(robots_depleted=1),
        {"PFDDR loses none"},
    ),
    (
        "PFDDR close to ideal",
        _set("combined, PFDDR", "blocks_excavated", 28.0),
        _set("combined, PFDDR", "blocks_excavated", 27.9),
    ),
    (
        "PFDDR far closer",
        _set("combined, no PFDDR", "blocks_excavated", 25.0),
        _set("combined, no PFDDR", "blocks_excavated", 25.1),
    ),
    (
        "power almost twice ideal",
        _set("combined, PFDDR", "power_consumed_pct", 1600.0),
        _set("combined, PFDDR", "power_consumed_pct", 1590.0),
    ),
    (
        "power almost twice ideal",
        _set("combined, PFDDR", "power_consumed_pct", 2200.0),
        _set("combined, PFDDR", "power_consumed_pct", 2210.0),
    ),
    (
        "power above no PFDDR",
        _set("combined, no PFDDR", "power_consumed_pct", 1650.0),
        _set("combined, no PFDDR", "power_consumed_pct", 1660.0),
    ),
    ("sensor ≈ 0.16", _dcs("sensor", [0.19]), _dcs("sensor", [0.195])),
    ("sensor ≈ 0.16", _dcs("sensor", [0.13]), _dcs("sensor", [0.125])),
    (
        "motor mostly < 0.3",
        _dcs("motor", [0.29, 0.29, 0.5, 0.1]),
        _dcs("motor", [0.3, 0.3, 0.5, 0.1]),
    ),
    (
        "motor occasionally much higher",
        _dcs("motor", [0.1, 0.2, 0.41]),
        _dcs("motor", [0.1, 0.2, 0.4]),
    ),
    (
        "excavation > 0.4",
        _dcs("excavation", [0.41, 0.41, 0.1]),
        _dcs("excavation", [0.4, 0.4, 0.9]),
    ),
    (
        "depth",
        _set("ideal", "tunnel_max_depth_m", 1.6),
        lambda g: g["motor, PFDDR"][2].update(tunnel_max_depth_m=1.8),
    ),
    ("recharges", _recharges([1] * 25 + [0] * 25), _recharges([1] * 24 + [0] * 26)),  # 0.5
    ("recharges", _recharges([2] * 24 + [1] * 26), _recharges([2] * 25 + [1] * 25)),  # 1.5
    (
        "ideal quiet",
        _set("ideal", "detections", []),
        lambda g: g["ideal"][0].update(detections=[{"subsystem": "motor", "dc": 0.0}]),
    ),
    (
        "PFDDR loses none",
        _set("sensor, PFDDR", "robots_depleted", 0),
        lambda g: g["sensor, PFDDR"][0].update(robots_depleted=1),
    ),
    (
        "no deadlocks",
        lambda g: g["ideal"][0].pop("deadlocks"),  # one run not measured
        lambda g: g["ideal"][0].update(deadlocks=1, deadlocked_s=40.0),
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_a_claim_holds_inside_its_tolerance_and_fails_outside(case):
    label, inside, outside, *also = case
    g = paper_like()
    inside(g)
    assert held(g, label) is True, verdicts(g)[label]
    g = paper_like()
    outside(g)
    assert held(g, label) is False, verdicts(g)[label]
    failed = {k for k, v in verdicts(g).items() if v.held is False}
    assert failed == {label, *(also[0] if also else ())}, failed  # and no other claim


def test_the_depleted_interval_scales_with_the_runs():
    assert claim_checks.depleted_interval(50) == (2, 18)  # 10 runs of 5, as the paper's
    lo, hi = claim_checks.depleted_interval(100)  # 20 runs: about twice the counts
    assert 5 <= lo <= 8 and 28 <= hi <= 34
    assert claim_checks.fisher_p(9, 50, 9, 50) == pytest.approx(1.0)


def test_with_no_runs_every_claim_is_not_measured():
    vs = verdicts({})
    assert all(v.held is None and v.figure.startswith("not measured") for v in vs.values())
    assert all(o.status == "not measured" for o in outcomes.checks({}))
    assert "| yes |" not in outcomes.outcome_table({})


@pytest.mark.parametrize(
    "label,why",
    [
        ("the only faulty robot dies", lambda g: g.pop(claims.MOTOR_1)),
        ("motor mostly < 0.3", _dcs("motor", [])),
        ("motor occasionally much higher", _dcs("motor", [0.1, 0.2])),  # 20 detections: too few
        ("depth", lambda g: [r.pop("tunnel_max_depth_m") for rs in g.values() for r in rs]),
        ("recharges", _set("ideal", "sim_time_s", 300.0)),  # no ideal run of 15 minutes
        ("no deadlocks", lambda g: [r.pop("deadlocks") for rs in g.values() for r in rs]),
        ("sensor ≈ 0.16", lambda g: g.pop("combined, PFDDR")),
    ],
)
def test_a_claim_without_its_runs_or_field_is_not_measured(label, why):
    g = paper_like()
    why(g)
    v = verdicts(g)[label]
    assert v.held is None and v.figure.startswith("not measured"), v
    assert all(o.status.split(" (")[0] != "no" for o in outcomes.checks(g))


def test_a_partly_measured_outcome_says_how_many_claims_were_measured():
    g = paper_like()
    del g[claims.MOTOR_1]
    motor = next(o for o in outcomes.checks(g) if o.statement.startswith("Motor degradation"))
    assert motor.status == "yes (1 of 2 claims measured)"
    g = copy.deepcopy(g)
    _set("motor, no PFDDR", "blocks_excavated", 34.0)(g)
    motor = next(o for o in outcomes.checks(g) if o.statement.startswith("Motor degradation"))
    assert motor.status == "no (1 of 2 claims measured)"


def test_the_table_keeps_its_columns_and_adds_the_tolerance():
    table = outcomes.outcome_table(paper_like())
    head, rule, *rows = table.splitlines()
    assert head.startswith("| outcome (docs/MODEL_NOTES.md) | reproduced | our figures | tolerance")
    assert rule == "|---|---|---|---|"
    assert len(rows) == len(claims.paper_claims())
    assert all(row.count("|") == 5 for row in rows)  # no stray pipe breaks a row
    assert "sensor ≈ 0.16: mean 0.16 ± 0.03" in table
    assert "✗" not in table and "✓" in table


def test_the_report_of_swarm_twin_outcomes_renders_every_group():
    text = outcomes.report(paper_like(), seeds=N_RUNS, duration=900.0, wall_s=1.0)
    assert f"| {claims.MOTOR_1} | {N_RUNS} |" in text
    assert text.count("| yes |") == len(claims.paper_claims())


def test_the_page_names_the_code_that_made_its_runs(tmp_path):
    code = "1054cbb6ae41, model version 5"
    sessions = [
        {"code": code, "executed": 60, "wall_s": 900.0},
        {"code": code, "executed": 40, "wall_s": 600.0},  # one code: named once
        {"code": "45d8c9a728ef, model version 5", "executed": 0, "wall_s": 1.0},
    ]
    (tmp_path / "campaign.json").write_text(json.dumps({"sessions": sessions}))
    assert outcomes.made_by(tmp_path) == "1054cbb6ae41, model version 5"
    assert outcomes.made_by(tmp_path / "none") == ""  # (the last session ran nothing)
    assert outcomes.wall_time_s(tmp_path, 5.0) == 1500.0
    assert outcomes.wall_time_s(tmp_path / "none", 5.0) == 5.0
    text = outcomes.report(
        paper_like(), seeds=N_RUNS, duration=900.0, wall_s=1.0, made_by=outcomes.made_by(tmp_path)
    )
    assert "Made by the code at 1054cbb6ae41, model version 5." in text
