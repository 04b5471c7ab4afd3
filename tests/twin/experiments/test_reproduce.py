"""Stored runs rerun bit for bit (twin.experiments.reproduce)."""

from __future__ import annotations

import json

from twin.experiments.lockstep import run_direct
from twin.experiments.reproduce import differing_fields, main, sample
from twin.protocol.config import RunConfig


def _store(tmp_path, result: dict, name: str = "a.json"):
    runs = tmp_path / "runs"
    runs.mkdir(exist_ok=True)
    (runs / name).write_text(json.dumps(result))


def test_a_stored_run_reruns_identically_and_a_changed_field_is_named(tmp_path, capsys):
    config = RunConfig(scenario="combined", seed=2, duration=5.0)
    result = json.loads(json.dumps(run_direct(config)))
    assert differing_fields(result) == []
    _store(tmp_path, result)
    assert main([str(tmp_path), "--runs", "1"]) == 0
    assert "1 of 1 stored runs reproduced" in capsys.readouterr().out
    result["blocks_excavated"] += 1
    _store(tmp_path, result, "b.json")
    assert main([str(tmp_path), "--runs", "2"]) == 1
    assert "b.json: DIFFERS in blocks_excavated" in capsys.readouterr().out


def test_the_sample_spreads_over_the_runs():
    assert sample(list(range(10)), 4) == [0, 2, 5, 7]
    assert sample(list(range(3)), 4) == [0, 1, 2]


def test_a_run_stored_before_a_field_was_added_still_reproduces():
    """A stored run's config lacks fields added since (``tunnel_dug_m``): at their default they
    leave the model as it was, so the rerun is no different (its config dict has one key more)."""
    config = RunConfig(scenario="combined", seed=2, duration=2.0)
    result = json.loads(json.dumps(run_direct(config)))
    del result["config"]["tunnel_dug_m"]
    assert differing_fields(result) == []
