"""Campaign files, seeds derived from the campaign, storage, resume, retry."""

from __future__ import annotations

import concurrent.futures as cf
import csv
import json

import pytest

import twin.experiments.plan as C
import twin.experiments.pool as W
import twin.experiments.runs as R
from twin.experiments.files import dumps_result
from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig

SMALL = """
name = "tiny"
replicates = 2
seed = 5
[base]
robots = 2
duration = 1.0
[grid]
scenario = ["ideal", "motor"]
faulty = [1]
"""


def test_grid_times_replicates_with_derived_seeds():
    camp = C.load(SMALL)
    assert camp.name == "tiny" and len(camp.runs) == 4
    assert len({c.seed for c in camp.runs}) == 4
    assert [c.seed for c in C.load(SMALL).runs] == [c.seed for c in camp.runs]
    other = C.load(SMALL.replace("seed = 5", "seed = 6"))
    assert {c.seed for c in other.runs}.isdisjoint({c.seed for c in camp.runs})
    assert {c.scenario for c in camp.runs} == {"ideal", "motor"}
    assert all(c.robots == 2 and c.duration == 1.0 for c in camp.runs)


@pytest.mark.parametrize(
    "text, where",
    [
        ("nonsense = 1", "nonsense"),
        ("[grid]\nwarp = [1]", "grid.warp"),
        ("[base]\nseed = 3", "base.seed"),
        ("[grid]\nrobots = []", "grid.robots"),
        ("[grid]\nrobots = [0]", "robots"),
        ("replicates = 0", "replicates"),
        ("[grid", "TOML"),
        ("", "no runs"),  # an empty file once ran one default 900 s experiment
        ("name = 'x'\nreplicates = 2", "no runs"),
    ],
)
def test_bad_campaign_files_name_the_key(text, where):
    with pytest.raises(C.CampaignError, match=where):
        C.load(text)


def test_runs_are_stored_resumed_and_tabled(tmp_path, monkeypatch):
    calls = []
    real = R._run_one

    def counting(config_dict):
        calls.append(config_dict["seed"])
        return real(config_dict)

    monkeypatch.setattr(R, "_run_one", counting)
    camp = C.load(SMALL)
    with cf.ThreadPoolExecutor(2) as ex:
        rows = R.run_campaign(camp, tmp_path, executor=ex)
    assert len(calls) == 4 and all(r["status"] == "ok" for r in rows)
    table = list(csv.DictReader((tmp_path / "runs.csv").open()))
    assert len(table) == 4 and {"scenario", "seed", "blocks_excavated"} <= set(table[0])
    # interrupted campaign: two runs' files are gone; a rerun does exactly those two
    lost = camp.runs[1:3]
    for c in lost:
        (tmp_path / "runs" / f"{c.digest()}.json").unlink()
    calls.clear()
    with cf.ThreadPoolExecutor(2) as ex:
        R.run_campaign(camp, tmp_path, executor=ex)
    assert sorted(calls) == sorted(c.seed for c in lost)
    # any single run re-run alone gives the stored result
    c = camp.runs[3]
    stored = json.loads((tmp_path / "runs" / f"{c.digest()}.json").read_text())
    assert json.loads(dumps_result(run_direct(c))) == stored


def test_a_failing_run_is_retried_once_then_recorded(tmp_path, monkeypatch):
    camp = C.load(SMALL)
    bad_seed = camp.runs[0].seed
    tries = []
    real = R._run_one

    def flaky(config_dict):
        if config_dict["seed"] == bad_seed:
            tries.append(1)
            raise RuntimeError("motor controller on fire")
        return real(config_dict)

    monkeypatch.setattr(R, "_run_one", flaky)
    with cf.ThreadPoolExecutor(2) as ex:
        rows = R.run_campaign(camp, tmp_path, executor=ex)
    assert len(tries) == 2
    status = {r["seed"]: r["status"] for r in rows}
    assert status[bad_seed] == "failed" and list(status.values()).count("ok") == 3
    failed = json.loads((tmp_path / "runs" / f"{camp.runs[0].digest()}.failed.json").read_text())
    assert "on fire" in failed["error"]


def test_local_worker_processes(tmp_path):
    camp = C.load(SMALL)
    rows = R.run_campaign(camp, tmp_path, workers=2)
    assert all(r["status"] == "ok" for r in rows)


def test_the_paper_campaign_has_the_papers_390_runs():
    camp = C.paper()
    assert len(camp.runs) == 390
    iso = [c for c in camp.runs if c.scenario in ("sensor", "excavation", "motor")]
    assert len(iso) == 360 and {c.faulty for c in iso} == set(range(6))
    assert sum(c.scenario == "ideal" for c in camp.runs) == 10
    assert sum(c.scenario == "combined" and c.pfddr for c in camp.runs) == 10
    assert all(c.duration == 900.0 and c.robots == 5 for c in camp.runs)
    assert len({c.digest() for c in camp.runs}) == 390


def test_local_workers_report_how_far_their_runs_got(tmp_path, monkeypatch, capsys):
    """The local pool's runs say how far they got while they run (a 50-robot hour takes
    minutes): a line per ``RUNNING_EVERY_S`` names each run still going and its simulated time;
    the results are those of a run without the reports."""
    monkeypatch.setattr(W, "REPORT_EVERY_S", 0.2)
    monkeypatch.setattr(W, "RUNNING_EVERY_S", 0.0)
    camp = C.Campaign("long", [RunConfig(scenario="ideal", robots=2, duration=150.0, seed=3)])
    rows = R.run_campaign(camp, tmp_path, workers=1)
    assert rows[0]["status"] == "ok"
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "running:" in ln]
    assert lines, "no line said what was still running"
    assert all("2 robots ideal PFDDR seed 3 " in ln and ln.endswith("/150 s") for ln in lines)
    stored = json.loads((tmp_path / "runs" / f"{camp.runs[0].digest()}.json").read_text())
    assert json.loads(dumps_result(run_direct(camp.runs[0]))) == stored
