"""``swarm-twin up --deploy FILE``: the deploy file is checked field by field, and the restart
policy's back-off. The supervisor live (restarts, stops, cleans up):
tests/system/test_supervisor_live.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from twin.launch.deploy import DeployError, RestartPolicy, load_deploy, parse_deploy

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize(
    "path", sorted((ROOT / "deploy" / "launch").glob("*.toml")), ids=lambda p: p.name
)
def test_shipped_deploy_files_are_valid(path):
    d = load_deploy(path)
    assert d.processes
    kinds = {p.kind for p in d.processes}
    assert kinds <= {"router", "world", "agent", "dashboard"}


def test_single_host_file_runs_world_agents_and_dashboard():
    d = load_deploy(ROOT / "deploy" / "launch" / "single-host.toml")
    names = [p.name for p in d.processes]
    assert names == ["world", "agent-1", "agent-2", "agent-3", "agent-4", "agent-5", "dashboard"]
    assert all(p.argv[p.argv.index("--run-id") + 1] == d.run_id for p in d.processes)


def test_agent_flags_get_their_robot_id():
    d = parse_deploy(
        {
            "host": {"run_id": "r1"},
            "process": [{"kind": "agent", "robots": [2, 7], "args": ["--user", "robot{id}"]}],
        }
    )
    assert [p.argv[-1] for p in d.processes] == ["robot2", "robot7"]
    assert [p.name for p in d.processes] == ["agent-2", "agent-7"]


BAD = [
    ({"hosts": {}}, "deploy.hosts: unknown key; allowed: host, process, restart"),
    (
        {"host": {"runid": "x"}, "process": [{"kind": "world"}]},
        "host.runid: unknown key; allowed: run_id, zenoh, prefix",
    ),
    ({"host": {"run_id": "a/b"}, "process": [{"kind": "world"}]}, "host.run_id: must be 1-64"),
    ({"process": []}, "process: at least one [[process]]"),
    (
        {"process": [{"kind": "wrld"}]},
        "process[0].kind: must be one of router, world, agent, dashboard, got 'wrld'",
    ),
    ({"process": [{"kind": "agent", "robots": 0}]}, "process[0].robots: a count must be in [1, "),
    ({"process": [{"kind": "agent", "robots": [1, 1]}]}, "process[0].robots: robot ids repeat"),
    ({"process": [{"kind": "world", "robots": 3}]}, "process[0].robots: only for kind"),
    ({"process": [{"kind": "world", "args": "--seed 3"}]}, "process[0].args: must be a list"),
    (
        {"process": [{"kind": "world", "args": ["--run-id", "x"]}]},
        "process[0].args: --run-id is set by the supervisor",
    ),
    (
        {"process": [{"kind": "world", "args": ["--scenario", "lunar"]}]},
        "process[0]: argument --scenario: invalid choice: 'lunar'",
    ),
    (
        {"process": [{"kind": "world", "args": ["--seeed", "1"]}]},
        "process[0]: unrecognized arguments: --seeed 1",
    ),
    ({"process": [{"kind": "world"}, {"kind": "world"}]}, "process[1].name: 'world' is used twice"),
    (
        {"process": [{"kind": "world", "restart": "sometimes"}]},
        "process[0].restart: must be one of on-failure, always, never, got 'sometimes'",
    ),
    (
        {"process": [{"kind": "world"}], "restart": {"backoff_factor": 0.5}},
        "restart.backoff_factor: must be a number in [1, 100], got 0.5",
    ),
    (
        {"process": [{"kind": "world"}], "restart": {"backoff_initial_s": 5, "backoff_max_s": 1}},
        "restart.backoff_max_s: must be >= backoff_initial_s (5), got 1",
    ),
    (
        {"process": [{"kind": "world"}], "restart": {"retries": 3}},
        "restart.retries: unknown key; allowed: backoff_initial_s",
    ),
]


@pytest.mark.parametrize("data,message", BAD, ids=[m.split(":")[0] for _, m in BAD])
def test_a_bad_deploy_file_names_the_field_and_what_it_allows(data, message):
    with pytest.raises(DeployError) as e:
        parse_deploy(data)
    assert message in str(e.value)


def test_cli_reports_a_bad_deploy_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[[process]]\nkind = "robot"\n')
    r = subprocess.run(
        [sys.executable, "-m", "twin.launch", "up", "--deploy", str(f)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert r.returncode == 2
    assert "process[0].kind: must be one of router, world, agent, dashboard" in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "twin.launch", "up", "--deploy", str(tmp_path / "no")],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert r.returncode == 2 and "--deploy: no such file" in r.stderr


def test_backoff_grows_to_its_cap():
    p = RestartPolicy(backoff_initial_s=0.5, backoff_factor=2, backoff_max_s=3)
    assert [p.delay(n) for n in range(1, 6)] == [0.5, 1.0, 2.0, 3.0, 3.0]
