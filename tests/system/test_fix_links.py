"""Two-way links for a fix (``RunConfig.fix_links``) in whole runs, and the trial that reruns
stored runs with them (``python -m twin.experiments.fix_links_trial``)."""

from __future__ import annotations

import json
import re

from twin.experiments import fix_links_trial
from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig

# sensors that fade fast: +0.03 dc every second, so within a minute and a half a robot's emitter
# reaches less than 0.6 m, short of the beacon from its slot (0.9 m) and of most neighbours,
# although it still hears the beacon (2.5 m, never degraded)
FAST_FADE = dict(scenario="sensor", faulty=5, pfddr=False, fault_rate=1.0, dc_step=0.03, seed=5)
FADE_S = 90.0


def _unlocalised(result) -> int:
    return sum(1 for r in result["robots"] if r["time_unlocalised_s"] > 0)


def test_with_two_way_links_faded_emitters_lose_their_fix_and_with_one_way_they_do_not():
    one = run_direct(RunConfig(duration=FADE_S, fix_links="one_way", **FAST_FADE))
    two = run_direct(RunConfig(duration=FADE_S, **FAST_FADE))  # two-way: the model
    assert _unlocalised(one) == 0  # one way: the beacon is heard from anywhere near the zone
    assert _unlocalised(two) >= 3
    assert two["localisation_losses"] >= 3


def test_the_trial_pairs_each_run_with_its_stored_one(tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    config = RunConfig(duration=FADE_S, fix_links="one_way", **FAST_FADE)  # as model version 8
    stored = json.loads(json.dumps(run_direct(config)))
    (runs / "a.json").write_text(json.dumps(stored))
    args = ["--runs", str(runs), "--seeds", "1", "--workers", "1", "--experiments", "sensor:5:0"]
    assert fix_links_trial.main([*args, "--fix-links", "one_way"]) == 0
    out = capsys.readouterr().out
    new, old = re.findall(r"sensor:5:0 +seed \S+ +(?:one_way|stored)\s+(.*)", out)[:2]
    assert new == old  # the stored run's own reading: the same run, bit for bit
    assert fix_links_trial.main([*args, "--fix-links", "two_way"]) == 0
    out = capsys.readouterr().out
    means = re.findall(r"runs 1 (two_way|stored) +.*unlocalised_robots (\S+)", out)
    assert dict(means)["stored"] == "0" and float(dict(means)["two_way"]) >= 3
