"""Campaigns at scale: a Dask cluster gives the local pool's runs.csv; an interrupted campaign
(SIGINT or SIGKILL) resumes without losing or redoing a run; figures and report.md."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import twin.experiments.campaign as CM
import twin.experiments.plan as C
import twin.experiments.runs as R
from twin.experiments import outcomes, report
from twin.launch.commands import main as cli

# one worker runs the whole module: its tests share module fixtures
pytestmark = pytest.mark.xdist_group("campaign_scale")

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]
SWARM_TWIN = [sys.executable, "-m", "twin.launch"]

# 2 configs x 2 replicates (small and short)
TINY = """
name = "tiny"
replicates = 2
seed = 11
[base]
robots = 3
duration = 20
[grid]
scenario = ["motor"]
faulty = [0, 2]
pfddr = [false]
"""

# long enough that a signal lands mid-campaign: 10 runs of about a second each
SLOW = """
name = "slow"
replicates = 5
seed = 3
[base]
robots = 3
duration = 30
[grid]
scenario = ["motor"]
faulty = [2]
pfddr = [false, true]
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def local_tiny(tmp_path_factory):
    """The tiny campaign on the local pool: the reference."""
    tmp = tmp_path_factory.mktemp("local")
    path = _write(tmp, "tiny.toml", TINY)
    assert CM.main(str(path), str(tmp / "out"), workers=2) == 0
    return path, tmp / "out"


def test_a_local_cluster_gives_the_local_pools_runs_csv(local_tiny, tmp_path):
    path, ref = local_tiny
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        assert (
            CM.main(str(path), str(tmp_path), workers=1, scheduler=cluster.scheduler_address) == 0
        )
    assert (tmp_path / "runs.csv").read_bytes() == (ref / "runs.csv").read_bytes()
    rows = list(csv.DictReader((tmp_path / "runs.csv").open()))
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    for r in rows:  # every stored results file, byte for byte
        name = f"{r['digest']}.json"
        assert (tmp_path / "runs" / name).read_bytes() == (ref / "runs" / name).read_bytes()
    meta = json.loads((tmp_path / "campaign.json").read_text())
    assert meta["sessions"][-1]["where"].startswith("dask scheduler tcp://127.0.0.1:")
    assert meta["sessions"][-1]["executed"] == 4
    assert (tmp_path / "report.md").is_file()


def test_on_a_cluster_a_failing_run_is_retried_once_then_recorded(tmp_path, monkeypatch):
    """Same retry semantics as the local pool; a retry is a new task, not dask's cached
    failure. The flaky run function travels to the workers by value (cloudpickle)."""
    camp = C.load(TINY)
    always, once = camp.runs[0].seed, camp.runs[1].seed
    log = tmp_path / "tries.log"
    real = R._run_one

    def flaky(config_dict):
        seed = config_dict["seed"]
        if seed in (always, once):
            with open(log, "a") as f:
                f.write(f"{seed}\n")
            if seed == always or log.read_text().split().count(str(seed)) < 2:
                raise RuntimeError(f"wheel fell off on {seed}")
        return real(config_dict)

    monkeypatch.setattr(R, "_run_one", flaky)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster, set_as_default=False) as client,
    ):
        rows = R.run_campaign(camp, tmp_path / "out", executor=client.get_executor(pure=False))
    tries = log.read_text().split()
    assert tries.count(str(always)) == 2 and tries.count(str(once)) == 2
    status = {r["seed"]: r["status"] for r in rows}
    assert status[always] == "failed" and status[once] == "ok"
    assert list(status.values()).count("ok") == 3
    failed = json.loads(
        (tmp_path / "out" / "runs" / f"{camp.runs[0].digest()}.failed.json").read_text()
    )
    assert "wheel fell off" in failed["error"]


def test_a_bad_scheduler_address_names_the_flag(tmp_path, capsys):
    path = _write(tmp_path, "tiny.toml", TINY)
    with pytest.raises(SystemExit) as e:
        cli(["campaign", str(path), "--out", str(tmp_path / "o"), "--scheduler", "nowhere:8786"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--scheduler" in err and "tcp://HOST:PORT" in err and "nowhere:8786" in err
    with pytest.raises(SystemExit):
        cli(
            [
                "campaign",
                str(path),
                "--out",
                str(tmp_path / "o"),
                "--scheduler",
                "tcp://127.0.0.1:99999",
            ]
        )
    assert "PORT in 1..65535" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import socket

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    path = _write(tmp_path, "tiny.toml", TINY)
    tries = []  # each Dask client the campaign opens: one try, bounded by its timeout, no retry
    real_client = distributed.Client

    def client(*args, **kwargs):
        tries.append(kwargs.get("timeout"))
        return real_client(*args, **kwargs)

    monkeypatch.setattr(distributed, "Client", client)
    code = CM.main(
        str(path), str(tmp_path / "o"), 1, scheduler=f"tcp://127.0.0.1:{port}", connect_timeout=2.0
    )
    assert code == 2 and tries == [2.0]
    err = capsys.readouterr().err
    assert f"--scheduler tcp://127.0.0.1:{port}: cannot connect within 2 s" in err
    assert not list((tmp_path / "o").glob("runs/*.json"))  # nothing ran


def test_without_distributed_the_scheduler_flag_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    path = _write(tmp_path, "tiny.toml", TINY)
    assert CM.main(str(path), str(tmp_path / "o"), 1, scheduler="tcp://127.0.0.1:8786") == 2
    assert "swarm-twin[cluster]" in capsys.readouterr().err


def _stored(out: Path) -> dict[str, tuple[int, int]]:
    """Stored runs, each with (inode, mtime): a rewrite changes both."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (out / "runs").glob("*.json")}


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "kill"])
def test_an_interrupted_campaign_resumes_with_no_run_lost_or_redone(tmp_path, sig):
    path = _write(tmp_path, "slow.toml", SLOW)
    out = tmp_path / "out"
    total = len(C.load(SLOW).runs)
    cmd = [*SWARM_TWIN, "campaign", str(path), "--out", str(out), "--workers", "1"]
    # its own session: the signal goes to the campaign and its worker, as Ctrl-C in a terminal
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 240
        while len(_stored(out) if (out / "runs").is_dir() else {}) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no run stored in 240 s"
            time.sleep(0.02)
        os.killpg(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "interrupted:" in err and "resumes" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    before = _stored(out)
    k = len(before)
    assert 2 <= k < total, f"{k} of {total} stored when interrupted: the test proves nothing"

    resumed = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{total} runs, {k} stored, {total - k} to run" in resumed.stderr
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["sessions"][-1]["executed"] == total - k  # exactly the runs not stored
    after = _stored(out)
    assert len(after) == total
    assert {n: after[n] for n in before} == before  # no stored run was done again
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == total and all(r["status"] == "ok" for r in rows)
    assert not list((out / "runs").glob("*.failed.json"))


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
            out += kids
            todo += kids
    return out


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_a_killed_local_worker_costs_a_retry_not_a_run(tmp_path):
    path = _write(tmp_path, "slow.toml", SLOW)
    out = tmp_path / "out"
    total = len(C.load(SLOW).runs)
    proc = subprocess.Popen(
        [*SWARM_TWIN, "campaign", str(path), "--out", str(out), "--workers", "1"],
        cwd=ROOT,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 240
        while len(_stored(out) if (out / "runs").is_dir() else {}) < 1:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no run stored in 240 s"
            time.sleep(0.02)
        workers = [
            p
            for p in _descendants(proc.pid)
            if b"resource_tracker" not in Path(f"/proc/{p}/cmdline").read_bytes()
        ]
        assert len(workers) == 1, workers
        os.kill(workers[0], signal.SIGKILL)  # the run it was doing dies with it
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, err
    assert "retrying" in err and "BrokenProcessPool" in err
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == total and all(r["status"] == "ok" for r in rows)
    assert json.loads((out / "campaign.json").read_text())["sessions"][-1]["executed"] == total


# the paper's campaign in small: every group, faults 6x faster so PFDDR flags within 60 s (a
# calibrated robot digs its first block after ~40 s)
SMALL_ISOLATION = """
name = "small-paper"
[base]
robots = 5
duration = 60
fault_rate = 0.9
[grid]
scenario = ["sensor", "excavation", "motor"]
faulty = [0, 5]
pfddr = [false, true]
"""
SMALL_COMBINATION = """
[base]
robots = 5
duration = 60
combined_rate_min = 0.5
combined_rate_max = 0.9
[grid]
scenario = ["combined"]
pfddr = [false, true]
"""
SMALL_IDEAL = """
[base]
robots = 5
duration = 60
[grid]
scenario = ["ideal"]
pfddr = [false]
"""

FIGURES = ("blocks_vs_faulty", "power_vs_faulty", "combination", "dc_at_detection")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_figures_and_report_for_the_papers_campaign_in_small(tmp_path, capsys):
    camp = C.Campaign(
        "small-paper",
        C.load(SMALL_ISOLATION).runs + C.load(SMALL_IDEAL).runs + C.load(SMALL_COMBINATION).runs,
    )
    out = tmp_path / "out"
    rows = R.run_campaign(camp, out, workers=2)
    assert len(rows) == 15 and all(r["status"] == "ok" for r in rows)
    md_path = report.write(out, camp.name)
    for stem in FIGURES:
        png = (out / "figures" / f"{stem}.png").read_bytes()
        assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 5000
        root = ET.fromstring((out / "figures" / f"{stem}.svg").read_bytes())
        assert root.tag.endswith("svg")
    md = md_path.read_text()
    assert md.startswith("# Campaign small-paper")
    assert "15 runs: 15 ok, 0 failed" in md
    for stem in FIGURES:
        assert f"](figures/{stem}.png)" in md and f"(figures/{stem}.svg)" in md
    groups = outcomes.group([json.loads(p.read_text()) for p in (out / "runs").glob("*.json")])
    found = outcomes.checks(groups)
    assert len(found) == len(outcomes.checks({}))  # every outcome, measured or not
    for o in found:  # every outcome stated with a verdict: every group is here but the
        # 1-faulty motor one, so only the detections (few in 60 s), the 15-minute recharges
        # and the deadlock fields (older runs lack them) may be unmeasured
        assert f"| {o.statement} |" in md
        assert f"| {o.statement} | {o.status} |" in md or f"| {o.statement} | **no** |" in md
        if not o.statement.startswith(("Detection", "(Twin)")):
            assert o.status.split(" (")[0] in ("yes", "no", "partly"), o
    assert "| scenario | faulty | pfddr |" in md  # the table of every configuration

    # regenerated from the stored runs, running nothing: the same report
    sessions = (out / "campaign.json").read_text()
    for p in (out / "figures").iterdir():
        p.unlink()
    md_path.unlink()
    assert cli(["campaign", "--report-only", str(out)]) == 0
    assert md_path.read_text() == md
    assert all((out / "figures" / f"{s}.png").is_file() for s in FIGURES)
    assert (out / "campaign.json").read_text() == sessions


def test_a_campaign_without_some_groups_plots_what_it_has(local_tiny):
    _, out = local_tiny  # motor only, 0 or 2 faulty robots, no PFDDR, no detections
    figs = {p.name for p in (out / "figures").iterdir()}
    assert figs == {
        "blocks_vs_faulty.png",
        "blocks_vs_faulty.svg",
        "power_vs_faulty.png",
        "power_vs_faulty.svg",
    }
    md = (out / "report.md").read_text()
    assert "not measured" in md and "combination.png" not in md
    assert "](figures/blocks_vs_faulty.png)" in md


def test_report_only_needs_a_runs_csv_or_the_campaign(tmp_path, capsys, local_tiny):
    path, ref = local_tiny
    assert cli(["campaign", "--report-only", str(tmp_path)]) == 2
    assert "no runs.csv" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli(["campaign", "--report-only", str(tmp_path), "--out", str(tmp_path)])
    assert "--report-only" in capsys.readouterr().err
    # with FILE: runs.csv rebuilt from the stored runs (e.g. after a kill), nothing run
    (ref / "runs.csv").rename(tmp_path / "runs.csv.bak")
    assert cli(["campaign", str(path), "--report-only", str(ref)]) == 0
    assert (ref / "runs.csv").read_bytes() == (tmp_path / "runs.csv.bak").read_bytes()


def test_retry_failed_runs_again_only_the_runs_recorded_as_failed(local_tiny, tmp_path, capsys):
    import shutil

    path, ref = local_tiny
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    digest = C.load(TINY).runs[2].digest()
    (out / "runs" / f"{digest}.json").unlink()
    (out / "runs" / f"{digest}.failed.json").write_text(
        json.dumps({"config": {}, "error": "RuntimeError: earlier failure"})
    )
    assert CM.main(str(path), str(out), 1) == 1  # a resume keeps the failure
    assert "4 runs, 4 stored, 0 to run" in capsys.readouterr().err
    assert "earlier failure" in (out / "report.md").read_text()
    assert CM.main(str(path), str(out), 1, retry_failed=True) == 0
    assert "4 runs, 3 stored, 1 to run" in capsys.readouterr().err
    assert (out / "runs.csv").read_bytes() == (ref / "runs.csv").read_bytes()
