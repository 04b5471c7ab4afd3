"""The beyond-the-paper page: tables and target decisions from stored runs, figures written,
missing parts named, older runs without the newer fields read; and one real tiny campaign."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twin.experiments.beyond import page as B
from twin.experiments.files import write_result
from twin.launch.commands import main as cli

PNG = b"\x89PNG\r\n\x1a\n"


def _run(
    scenario="combined",
    pfddr=True,
    detector="median",
    diagnostics="off",
    seed=0,
    blocks=20,
    power=1000.0,
    depleted=0,
    dets=(),
    robots=5,
    duration=900.0,
    width=0.8,
    chain=None,
    loc=None,
    old=False,
):
    """A results file shaped like twin.world.metrics.results(); ``old``: as stored before the
    detector/diagnostics options and the repair, chain and localisation fields existed."""
    config = {
        "scenario": scenario,
        "pfddr": pfddr,
        "robots": robots,
        "seed": seed,
        "duration": duration,
        "tunnel_width_m": width,
        "faulty": 0,
        "run_id": "campaign",
    }
    if not old:
        config |= {"detector": detector, "diagnostics": diagnostics}
    detections = []
    for k, (sub, dc, t, repaired) in enumerate(dets):
        d = {"robot": 1 + k % robots, "subsystem": sub, "t": t, "dc": dc, "false_alarm": dc < 0.05}
        if not old:
            d["repaired_t"] = repaired
        detections.append(d)
    out = {
        "version": "0.1.0",
        "config": config,
        "seed": seed,
        "sim_time_s": duration,
        "blocks_excavated": blocks,
        "power_consumed_pct": power,
        "robots_depleted": depleted,
        "detections": detections,
        "tunnel_depth_m": 1.0,
        "mass_deposited": float(blocks),
        "robots": [
            {"id": i + 1, "blocks": 0, "depleted": False, "energy_pct": 0.0}
            | ({} if old else {"localisation_losses": 0, "chain_breaks": 0})
            for i in range(robots)
        ],
    }
    if not old:
        out["localisation_losses"] = loc if loc is not None else 0
        out["comm_chain_breaks"] = chain if chain is not None else 0
    return out


def _store(root: Path, part: str, runs: list[dict], model: int | None = None) -> None:
    """Runs as a campaign stores them, with the session record naming the code that made them
    (the current model unless ``model`` says otherwise)."""
    import json as _json

    from twin.protocol import params

    for i, r in enumerate(runs):
        write_result(root / part / "runs" / f"{i:04d}{r['seed']:04d}.json", r)
    version = params.MODEL_VERSION if model is None else model
    (root / part / "campaign.json").write_text(
        _json.dumps(
            {"sessions": [{"executed": len(runs), "code": f"abc123, model version {version}"}]}
        )
    )


def _good_dets(scale=1.0):
    return [
        ("sensor", 0.15 * scale, 100.0, 130.0),
        ("motor", 0.12 * scale, 200.0, 260.0),
        ("excavation", 0.18 * scale, 300.0, 330.0),
    ]


def _detectors_set(n=3):
    """Every arm of campaigns/detectors.toml, n seeds each; numbers chosen to decide targets."""
    runs = []
    for s in range(n):
        runs += [
            _run("ideal", pfddr=False, seed=s, blocks=30, power=1000.0),
            _run("combined", pfddr=False, seed=s, blocks=18, power=1100.0, depleted=2),
        ]
        for det, diag in (
            ("median", "off"),
            ("reactive", "off"),
            ("trend", "off"),
            ("median", "periodic"),
            ("trend", "periodic"),
        ):
            fa = [("motor", 0.01, 50.0, 80.0)] if det == "reactive" and s == 0 else []
            runs.append(
                _run(
                    "ideal",
                    detector=det,
                    diagnostics=diag,
                    seed=s,
                    blocks=30,
                    power=1000.0,
                    dets=fa,
                )
            )
        runs.append(
            _run(
                detector="median",
                seed=s,
                blocks=20 + s,
                power=1400.0,
                dets=_good_dets(1.5) + [("excavation", 0.45, 400.0, None)],
            )
        )
        runs.append(
            _run(
                detector="reactive",
                seed=s,
                blocks=15,
                power=1500.0,
                depleted=1,
                dets=[("motor", 0.6, 500.0, 700.0), ("excavation", 0.7, 600.0, None)],
            )
        )
        runs.append(_run(detector="trend", seed=s, blocks=28, power=1200.0, dets=_good_dets()))
        runs.append(
            _run(
                detector="median",
                diagnostics="periodic",
                seed=s,
                blocks=21,
                power=1450.0,
                dets=_good_dets(1.5),
            )
        )
        runs.append(
            _run(
                detector="trend",
                diagnostics="periodic",
                seed=s,
                blocks=27,
                power=1250.0,
                dets=_good_dets(),
            )
        )
    return runs


def _verdicts(targets):
    return {
        t.name.split(",")[-1].strip() if "dc" in t.name else t.name.split(" (")[0]: t.met
        for t in targets
    }


def test_targets_are_decided_against_the_ideal_control():
    runs = _detectors_set()
    comb, ideal = B.by_arm(runs, "combined"), B.by_arm(runs, "ideal")
    control = ideal[B.CONTROL]
    trend = B.targets(comb[B.TREND], ideal[B.TREND], control)
    assert all(t.met is True for t in trend)  # 1.2x power, 93% blocks, dc 0.15/0.12/0.18
    power = next(t for t in trend if t.name.startswith("power"))
    assert power.value.startswith("1.20×")
    blocks = next(t for t in trend if t.name.startswith("blocks"))
    assert blocks.value.startswith("93%")
    median = _verdicts(B.targets(comb[B.MEDIAN], ideal[B.MEDIAN], control))
    # power 1.4x, blocks 21/30 = 70%; dc sensor 0.225, motor 0.18, excavation (0.27+0.45)/2
    assert median == {
        "0 robots depleted": True,
        "0 false alarms": True,
        "sensor": False,
        "motor": True,
        "excavation": False,
        "power ≤ 1.3× ideal control": False,
        "blocks ≥ 90% of ideal control": False,
    }
    reactive = _verdicts(B.targets(comb[B.REACTIVE], ideal[B.REACTIVE], control))
    assert reactive["0 robots depleted"] is False and reactive["0 false alarms"] is False
    assert reactive["sensor"] is False  # never detected in combined: a miss, not a pass


def test_targets_without_data_are_undecided():
    runs = [_run(detector="trend", dets=_good_dets())]
    t = {x.name: x for x in B.targets(runs, [], [])}
    assert t["0 false alarms (ideal runs)"].met is None
    assert t["0 false alarms (ideal runs)"].verdict == "no data"
    assert t["power ≤ 1.3× ideal control"].met is None
    assert t["0 robots depleted (combined)"].met is True


def test_shares_delays_and_false_alarms():
    runs = [
        _run(
            dets=[
                ("excavation", 0.1, 10.0, 20.0),
                ("excavation", 0.2, 10.0, 40.0),
                ("excavation", 0.35, 10.0, None),
                ("excavation", 0.25, 10.0, 30.0),
                ("excavation", 0.02, 10.0, 11.0),
            ]
        )
    ]
    share, n = B.share_below(runs, "excavation")
    assert (share, n) == (0.75, 4)  # the false alarm (dc 0.02) is counted apart
    assert B.false_alarms(runs) == 1
    assert B.repair_delays(runs[0]) == [10.0, 30.0, 20.0]
    assert B.unrepaired(runs) == 1
    assert B.run_mean_dc(runs[0], "excavation") == pytest.approx(0.225)
    assert B.unrepaired([_run(dets=[("motor", 0.2, 1.0, None)], old=True)]) is None
    assert (B.fmt([]), B.fmt([3.0]), B.fmt([1.0, 3.0])) == ("-", "3.0", "2.0 ± 1.4")


def test_the_page_from_a_full_detectors_set(tmp_path):
    _store(tmp_path, "detectors", _detectors_set())
    out = tmp_path / "beyond.md"
    assert cli(["beyond", "--results", str(tmp_path), "--out", str(out)]) == 0
    page = out.read_text()
    for head in (
        "## 1. Reactive",
        "## 2. Periodic",
        "## 3. Each detector",
        "## 4. Scaling",
        "## Headline",
        "## Missing",
    ):
        assert head in page
    assert "swarm-twin campaign campaigns/detectors.toml --out" in page
    assert "swarm-twin beyond" in page
    # item 1: reactive column, blocks 15.0 ± 0.0 vs PFDDR 21.0 ± 1.0; repair time 10+30+30/3
    assert "| blocks excavated | 18.0 ± 0.0 | 21.0 ± 1.0 | 15.0 ± 0.0 |" in page
    assert "| detections never repaired | 0 | 3 | 3 |" in page  # the control has no detections
    assert "| false alarms, ideal runs (runs) | 0 (3) | 0 (3) | 1 (3) |" in page
    # item 2: PFDDR median off: 3 of 6 excavation dc < 0.3 -> 50%, periodic: 100%
    assert "| PFDDR (median) | 3 | 6 | 0.360 ± 0.000 | 50% | not met | 0 | met |" in page
    assert "| PFDDR (median) + periodic diagnostics | 3 | 3 | 0.270 ± 0.000 | 100% | met |" in page
    # item 3: trend meets all seven
    assert "| targets met | 3 of 7 | 0 of 7 | 7 of 7 | 3 of 7 | 7 of 7 |" in page
    assert "**trend**: 7 of 7 targets met." in page
    assert (
        "**PFDDR (median) + periodic diagnostics**: 100% of 3 excavation detections below "
        "dc_E 0.3 (target ≥ 90%: met; without diagnostics 50% of 6)"
    ) in page
    # nothing of the detectors is missing; scaling and the real-time factor are
    missing = page.split("## Missing")[1].split("## 1.")[0]
    assert "detectors" not in missing
    assert "scaling: no runs" in missing and "rtf.json" in missing
    for stem in ("reactive_vs_pfddr", "excavation_dc"):
        png = tmp_path / "figures" / f"{stem}.png"
        assert png.read_bytes()[:8] == PNG
        assert f"](figures/{stem}.png)" in page
    before = out.read_bytes()
    assert cli(["beyond", "--results", str(tmp_path), "--out", str(out)]) == 0
    assert out.read_bytes() == before  # the same runs, the same page


def test_missing_configurations_are_named(tmp_path):
    runs = [
        r
        for r in _detectors_set(2)
        if r["config"]["detector"] != "reactive"
        and not (r["config"]["scenario"] == "ideal" and r["config"]["detector"] == "trend")
    ]
    _store(tmp_path, "detectors", runs)
    text, missing = B.build(tmp_path, tmp_path / "beyond.md")
    (line,) = [m for m in missing if m.startswith("detectors")]
    assert "reactive (combined, ideal)" in line and "trend (ideal)" in line
    assert "trend + periodic diagnostics (ideal)" in line
    assert "no ideal runs: **no data**" in text


def test_nothing_stored_yet(tmp_path):
    out = tmp_path / "docs" / "beyond.md"
    assert cli(["beyond", "--results", str(tmp_path / "none"), "--out", str(out)]) == 0
    page = out.read_text()
    assert "_No detector runs yet._" in page and "_No scaling runs yet._" in page
    assert "detectors (items 1-3): no runs" in page and "- _No results yet._" in page


def test_old_runs_without_the_new_fields(tmp_path):
    old = [
        _run("combined", pfddr=p, seed=s, old=True, dets=_good_dets() if p else [])
        for s in range(2)
        for p in (False, True)
    ]
    old += [_run("ideal", pfddr=False, seed=s, old=True) for s in range(2)]
    _store(tmp_path, "detectors", old)
    _store(
        tmp_path,
        "scaling",
        [
            _run("combined", pfddr=p, robots=n, seed=s, old=True)
            for n in (5, 10)
            for p in (False, True)
            for s in range(2)
        ],
    )
    text, _ = B.build(tmp_path, tmp_path / "beyond.md")
    assert "| detection to repair, s | - | - |" in text
    assert "| detections never repaired | 0 | - |" in text  # none to repair | not recorded
    assert (
        "| 5 | off | 2 | 20.0 ± 0.0 | 4.00 ± 0.00 | 50.0 ± 0.0 | 0.00 ± 0.00 | - | - | 1000 ± 0 |"
        in text
    )


def test_scaling_and_the_real_time_factor(tmp_path):
    runs = []
    for n in (5, 10, 20):
        for p in (False, True):
            for s in range(3):
                runs.append(
                    _run(
                        "combined",
                        pfddr=p,
                        robots=n,
                        seed=s,
                        duration=3600.0,
                        width=1.6,
                        blocks=n * 4 + s + 10 * p,
                        depleted=0 if p else 1,
                        chain=n + s,
                        loc=2 * s,
                    )
                )
    _store(tmp_path, "scaling", runs)
    (tmp_path / "scaling" / "runs" / "x.failed.json").write_text('{"error": "boom"}')
    (tmp_path / "scaling" / "runs" / "broken.json").write_text('{"config": ')
    # the shape bench.scaling --out writes (one run's rtf NaN: not measurable, shown "-")
    (tmp_path / "rtf.json").write_text(
        json.dumps(
            {
                "host": "x86_64, 2 cores",
                "runs": [
                    {
                        "mode": "direct",
                        "robots": 5,
                        "clock": "lockstep",
                        "rtf": 40.0,
                        "speed": None,
                    },
                    {
                        "mode": "lockstep",
                        "robots": 5,
                        "clock": "lockstep",
                        "rtf": 12.5,
                        "speed": None,
                    },
                    {
                        "mode": "realtime",
                        "robots": 5,
                        "clock": "realtime",
                        "rtf": 9.0,
                        "speed": 100.0,
                        "keeps_up": False,
                    },
                    {
                        "mode": "realtime-1x",
                        "robots": 5,
                        "clock": "realtime",
                        "rtf": 1.0,
                        "speed": 1.0,
                        "keeps_up": True,
                    },
                    {
                        "mode": "direct",
                        "robots": 50,
                        "clock": "lockstep",
                        "rtf": 3.25,
                        "speed": None,
                    },
                    {"mode": "lockstep", "robots": 50, "clock": "lockstep", "rtf": float("nan")},
                    {"robots": "x", "mode": "direct"},
                ],
            }
        )
    )
    text, missing = B.build(tmp_path, tmp_path / "beyond.md")
    assert "`combined`, 3600 s simulated, corridor 1.6 m" in text
    # 20 robots, PFDDR on: blocks 90, 91, 92 (per robot 4.5, 4.55, 4.6; energy 1000 % over
    # them); chain breaks 20, 21, 22; losses 0, 2, 4; no deadlocks field: 0
    assert (
        "| 20 | on | 3 | 91.0 ± 1.0 | 4.55 ± 0.05 | 11.0 ± 0.1 | 0.00 ± 0.00 | 21.0 ± 1.0 "
        "| 2.0 ± 2.0 | 1000 ± 0 | 0 |"
    ) in text
    assert "| 20 | off | 3 | 81.0 ± 1.0 | 4.05 ± 0.05 | 12.3 ± 0.2 | 1.00 ± 0.00 |" in text
    assert "| robots | direct | lockstep | realtime | realtime-1x |" in text
    assert "| 5 | 40.00 | 12.50 | 9.00 (slow) | 1.00 (keeps up) |" in text
    assert "| 50 | 3.25 | - | - | - |" in text
    assert "**Real-time factor** at 50 robots: direct 3.25." in text
    assert "on x86_64, 2 cores" in text and "`realtime` asked" not in text  # none in the file
    assert any(
        "5 robots ideal, 10 robots ideal, 20 robots ideal, 50 robots ideal, "
        "50 robots combined PFDDR off, 50 robots combined PFDDR on" in m
        for m in missing
    )
    assert any("1 unreadable run files (broken.json)" in m for m in missing)
    assert not any("rtf" in m for m in missing)
    for stem in ("scaling", "rtf"):
        assert (tmp_path / "figures" / f"{stem}.png").read_bytes()[:8] == PNG
    # the benchmark's own plot, when there, is shown rather than redrawn
    (tmp_path / "rtf.png").write_bytes(PNG)
    text, _ = B.build(tmp_path, tmp_path / "beyond.md")
    assert "](rtf.png)" in text and "figures/rtf.png" not in text
    # an older shape: "rows" keyed by clock
    (tmp_path / "rtf.json").write_text(
        json.dumps({"rows": [{"robots": 10, "clock": "lockstep", "rtf": 7.0}]})
    )
    text, _ = B.build(tmp_path, tmp_path / "beyond.md")
    assert "| 10 | 7.00 |" in text
    (tmp_path / "rtf.json").write_text("not json")
    text, missing = B.build(tmp_path, tmp_path / "beyond.md")
    assert any("rtf.json` unreadable" in m and "bench.scaling --out" in m for m in missing)
    assert f"`{tmp_path.as_posix()}/rtf.json` is unreadable" in text


def test_scaling_runs_of_several_variants_are_told_apart(tmp_path):
    runs = [
        _run(scen, pfddr=p, robots=n, seed=s, blocks=n + (scen == "ideal") * 100)
        for scen in ("combined", "ideal")
        for n in (5, 50)
        for p in (False, True)
        for s in range(2)
    ]
    _store(tmp_path, "scaling", runs)
    text, _ = B.build(tmp_path, tmp_path / "beyond.md")
    assert "| variant | robots | PFDDR |" in text
    assert "| scenario ideal | 50 | on | 2 | 150.0 ± 0.0 |" in text
    assert "| scenario combined | 50 | on | 2 | 50.0 ± 0.0 |" in text
    assert "PFDDR on (scenario ideal): 150.0 blocks, 0 depleted in 2 runs" in text


TINY = """
name = "tiny-beyond"
replicates = 1
seed = 4
paired = ["detector", "diagnostics", "pfddr"]
[base]
robots = 3
duration = 40
combined_rate_min = 0.5   # fast degradation: detections within 40 s
combined_rate_max = 0.6
[[grid]]
scenario = ["combined", "ideal"]
pfddr = [false]
[[grid]]
scenario = ["combined"]
pfddr = [true]
"""


def test_a_real_tiny_campaign_then_the_page(tmp_path):
    toml = tmp_path / "tiny.toml"
    toml.write_text(TINY)
    results = tmp_path / "beyond"
    assert cli(["campaign", str(toml), "--out", str(results / "detectors"), "--workers", "1"]) == 0
    runs, bad = B.read_runs(results / "detectors" / "runs")
    assert len(runs) == 3 and not bad
    seeds = {(r["config"]["scenario"], r["config"]["pfddr"]): r["seed"] for r in runs}
    assert seeds["combined", False] == seeds["combined", True] != seeds["ideal", False]
    out = tmp_path / "beyond.md"
    assert cli(["beyond", "--results", str(results), "--out", str(out)]) == 0
    page = out.read_text()
    assert "| runs (combined) | 1 | 1 |" in page
    pf = next(r for r in runs if r["config"]["pfddr"] and r["config"]["scenario"] == "combined")
    motor = [d["dc"] for d in pf["detections"] if d["subsystem"] == "motor"]
    assert motor, "the fast-degrading tiny run detects motor faults"
    cells = {
        line.split(" | ")[0]: line.split(" | ")[1:]
        for line in page.splitlines()
        if line.startswith("| ")
    }
    assert cells["| dc at detection, motor"] == ["-", f"{sum(motor) / len(motor):.3f} |"]
    delays = B.repair_delays(pf)
    if delays:  # repairs recorded: the table shows their mean
        assert cells["| detection to repair, s"][1].startswith(f"{sum(delays) / len(delays):.1f}")
    assert "ideal control (scenario `ideal`, PFDDR off, 1 runs)" in page
    assert "reactive (combined, ideal)" in page  # the tiny campaign has no reactive runs
    assert (results / "figures" / "reactive_vs_pfddr.png").read_bytes()[:8] == PNG
    assert "](beyond/figures/reactive_vs_pfddr.png)" in page


def test_the_page_names_the_code_of_each_campaign_and_flags_an_older_model(tmp_path):
    import json as _json

    from twin.experiments.beyond.page import made_by
    from twin.protocol import params

    def camp(code):
        d = tmp_path / code.replace(" ", "_").replace(",", "")
        d.mkdir()
        (d / "campaign.json").write_text(
            _json.dumps({"sessions": [{"executed": 3, "code": code}, {"executed": 0, "code": "x"}]})
        )
        return d

    now = f"abc123, model version {params.MODEL_VERSION}"
    assert made_by(camp(now)) == (now, True)
    old = f"abc123, model version {params.MODEL_VERSION - 1}"
    assert made_by(camp(old)) == (old, False)
    assert made_by(tmp_path / "nothing")[1] is False  # before the code was recorded: stale


def test_the_page_lists_a_campaign_of_an_older_model_as_stale(tmp_path):
    from twin.protocol import params

    _store(tmp_path, "detectors", _detectors_set(1), model=params.MODEL_VERSION - 1)
    out = tmp_path / "beyond.md"
    assert cli(["beyond", "--results", str(tmp_path), "--out", str(out)]) == 0
    missing = out.read_text().split("## Missing")[1].split("## 1.")[0]
    assert "**detectors: stale**" in missing
    assert f"model version {params.MODEL_VERSION - 1}" in missing


def _area_run(dug: float, faulty: int, pfddr: bool, unlocalised: list[float], seed=0, chain=0):
    r = _run(scenario="sensor", pfddr=pfddr, seed=seed, robots=len(unlocalised), chain=chain)
    r["config"] |= {"faulty": faulty, "tunnel_dug_m": dug, "tunnel_width_m": 1.6}
    for robot, s in zip(r["robots"], unlocalised, strict=True):
        robot["time_unlocalised_s"] = s
    r["localisation_losses"] = sum(s > 0 for s in unlocalised)
    return r


def test_the_conjecture_short_and_long_tunnel_against_sensor_faults(tmp_path):
    """Section 5: per tunnel, faulty count and PFDDR, the robots that lost their fix and their
    time without one; the headline says from how many faulty robots more of them lose it."""
    runs = []
    for seed in (0, 1):
        runs += [
            _area_run(0.0, 0, False, [0, 0, 0, 0], seed),
            _area_run(0.0, 2, False, [0, 0, 0, 5.0], seed),
            _area_run(0.0, 4, False, [0, 0, 3.0, 5.0], seed),
            _area_run(8.0, 0, False, [0, 0, 0, 2.0], seed, chain=3),
            _area_run(8.0, 2, False, [0, 1.0, 4.0, 2.0], seed, chain=5),
            _area_run(8.0, 4, False, [1.0, 1.0, 4.0, 2.0], seed),
            _area_run(8.0, 2, True, [0, 0, 0, 1.0], seed),
            _area_run(8.0, 0, False, [0, 0, 0, 0], seed) | {"chain": "staying"},
        ]
    for r in runs:
        if r.pop("chain", None):
            r["config"]["chain_links"] = "staying"
    _store(tmp_path, "sensor_area", runs)
    out = tmp_path / "docs" / "beyond.md"
    assert cli(["beyond", "--results", str(tmp_path), "--out", str(out)]) == 0
    page = out.read_text()
    assert "## 5. The conjecture: sensor faults on a larger area" in page
    assert (
        "| long (found dug 8 m) | 2 | off | 2 | 3.0 ± 0.0 | 7 ± 0 | 3.0 ± 0.0 | 5.0 ± 0.0 "
        "| 20.0 ± 0.0 | 0.0 ± 0.0 |" in page
    )
    assert "| short | 4 | off | 2 | 2.0 ± 0.0 | 8 ± 0 |" in page
    assert "| long (found dug 8 m), staying links | 0 | off | 2 | 0.0 ± 0.0 | 0 ± 0 |" in page
    assert (
        "**The conjecture** (sensor faults on a larger area, PFDDR off): short tunnel: 0.0 "
        "robots lose their fix with no fault, at least one more from 2 sensor-faulty on; long "
        "(found dug 8 m) tunnel: 1.0 robots lose their fix with no fault, at least one more "
        "from 2 sensor-faulty on; long (found dug 8 m) tunnel, staying links: 0.0 robots lose "
        "their fix with no fault, no more with any." in page
    )
    assert (tmp_path / "figures" / "conjecture.png").is_file()
    assert "campaigns/sensor_area.toml" in page


def _grid(ideal, on_blocks, off_blocks, on_depleted=0, sizes=(5, 10, 20, 50), seeds=3, **kw):
    """Scaling runs: ``ideal``, ``on_blocks``, ``off_blocks`` map a size to its blocks."""
    return [
        _run(
            scen,
            pfddr=pf,
            robots=n,
            seed=s,
            duration=3600.0,
            width=1.6,
            blocks=b[n],
            depleted=on_depleted if pf else 2,
            **kw,
        )  # fmt: skip
        for scen, pf, b in (
            ("ideal", False, ideal),
            ("combined", True, on_blocks),
            ("combined", False, off_blocks),
        )  # fmt: skip
        for n in sizes
        for s in range(seeds)
    ]


def test_the_scaling_targets_are_judged_on_the_stored_runs():
    from twin.experiments.beyond.scaling import scaling_targets

    ideal = {5: 80, 10: 150, 20: 230, 50: 400}  # 1.88x, 2.88x, 5.0x
    runs = _grid(ideal, {5: 60, 10: 90, 20: 100, 50: 70}, {5: 50, 10: 95, 20: 80, 50: 60})
    for r in runs:
        r["deadlocks"] = 0
    got = {t.name: (t.value, t.met) for t in scaling_targets(runs)}
    assert got["ideal blocks at 10 robots ≥ 1.8× those at 5"] == (
        "1.88× (150.0 against 80.0)",
        True,
    )
    assert got["ideal blocks at 20 robots ≥ 3× those at 5"][1] is False  # 2.88x
    assert got["ideal blocks at 50 robots ≥ 5× those at 5"][1] is True
    assert got["combined with PFDDR: 0 robots depleted at every size"] == (
        "5: 0, 10: 0, 20: 0, 50: 0", True)  # fmt: skip
    more = got["combined: blocks with PFDDR ≥ without at every size (on / off)"]
    assert more == ("5: 60.0 / 50.0, 10: 90.0 / 95.0, 20: 100.0 / 80.0, 50: 70.0 / 60.0", False)
    assert got["0 deadlocks in every scaling run"] == ("0 in 36 runs", True)
    assert got["≥ 3 seeds per size and arm"] == ("all", True)


def test_scaling_targets_without_their_runs_are_undecided_never_met():
    from twin.experiments.beyond.scaling import scaling_targets

    blocks = {5: 80, 10: 150, 20: 250}
    runs = _grid(blocks, blocks, blocks, sizes=(5, 10, 20), seeds=2)
    runs[0]["deadlocks"] = 1  # one run deadlocked once; the others carry no field
    got = {t.name: (t.value, t.met) for t in scaling_targets(runs)}
    assert got["ideal blocks at 50 robots ≥ 5× those at 5"] == ("no ideal runs at 50", None)
    # no runs at 50: nothing failed, so not decided
    dep = got["combined with PFDDR: 0 robots depleted at every size"]
    assert dep == ("5: 0, 10: 0, 20: 0; no runs at 50", None)
    assert got["0 deadlocks in every scaling run"] == ("1 in 1 runs (17 without the field)", False)
    seeds_value, seeds_met = got["≥ 3 seeds per size and arm"]
    assert (
        seeds_met is False
        and "5 ideal: 2" in seeds_value
        and "50 combined PFDDR on: 0" in seeds_value
    )
    # a size with a robot depleted under PFDDR fails, whatever is absent
    bad = _grid(blocks, blocks, blocks, on_depleted=1, sizes=(5,), seeds=1)
    got = {t.name: t.met for t in scaling_targets(bad)}
    assert got["combined with PFDDR: 0 robots depleted at every size"] is False
