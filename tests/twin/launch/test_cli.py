"""The command line: argument errors name the flag and the allowed values; runs end cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

CLI = [sys.executable, "-m", "twin.launch"]


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize(
    "args, flag, allowed",
    [
        (["--robots", "0"], "--robots", "[1, 50]"),
        (["--robots", "many"], "--robots", "[1, 50]"),
        (["--scenario", "meteor"], "--scenario", "ideal"),
        (["--duration", "-5"], "--duration", "[0.01"),
        (["--faulty", "6"], "--faulty", "robots (5)"),
        (["--clock", "sundial"], "--clock", "lockstep"),
        (["--seed", "-1"], "--seed", "[0,"),
        (["--run-id", "a/b"], "--run-id", "letters"),
    ],
)
def test_bad_arguments_name_the_flag(args, flag, allowed):
    r = _run("run", *args)
    assert r.returncode == 2
    assert flag in r.stderr and allowed in r.stderr, r.stderr


@pytest.mark.parametrize("port", ["99999", "0", "http"])
def test_a_bad_dashboard_port_fails_before_anything_starts(port):
    r = _run("up", "--port", port, timeout=60)
    assert r.returncode == 2 and "--port" in r.stderr and "[1, 65535]" in r.stderr, r.stderr


@pytest.mark.parametrize(
    "out, why",
    [
        ("afile/x.json", "not a directory"),
        (".", "is a directory"),
        ("/proc/nope/x.json", "cannot create files in /proc"),  # even as root
    ],
)
def test_an_unusable_out_fails_before_the_run(tmp_path, out, why):
    (tmp_path / "afile").write_text("")
    r = subprocess.run(
        [*CLI, "run", "--in-process", "--transport", "direct", "--out", out],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[3])},
    )
    assert r.returncode == 2 and "--out" in r.stderr and why in r.stderr, r.stderr
    assert "blocks_excavated" not in r.stdout  # nothing ran


def test_a_result_that_cannot_be_written_at_the_end_goes_to_a_fallback_file(tmp_path):
    from twin.experiments.files import save_result

    where = save_result(tmp_path / "gone" / "x.json", {"a": 1})  # the parent is created
    assert where == tmp_path / "gone" / "x.json"
    (tmp_path / "file").write_text("")
    where = save_result(tmp_path / "file" / "x.json", {"a": 1})  # a file where a folder must be
    assert where != tmp_path / "file" / "x.json" and json.loads(where.read_text()) == {"a": 1}
    where.unlink()


def test_a_sigterm_as_a_process_ends_prints_no_traceback():
    # the signal lands while main is returning (seen from `up`: an agent's traceback from the
    # final flush); the process still exits 130, quietly
    code = (
        "import os, signal, twin.launch.commands as c\n"
        "from twin.protocol.process import terminate_as_interrupt\n"
        "def main(argv=None):\n"
        "    signal.signal(signal.SIGTERM, terminate_as_interrupt)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return 0\n"
        "c.main = main\n"
        "c.entry([])\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 130 and "Traceback" not in r.stderr, r.stderr


def test_agent_id_is_checked():
    r = _run("agent", "--id", "0")
    assert r.returncode == 2 and "--id" in r.stderr


def test_missing_zenoh_config_file_is_a_clear_error(tmp_path):
    r = _run("agent", "--id", "1", "--config", str(tmp_path / "nope.json5"))
    assert r.returncode == 2 and "--config" in r.stderr


def test_in_process_run_writes_results(tmp_path, run_id):
    out = tmp_path / "result.json"
    r = _run(
        "run",
        "--in-process",
        "--transport",
        "direct",
        "--duration",
        "5",
        "--seed",
        "1",
        "--run-id",
        run_id,
        "--out",
        str(out),
        "-q",
    )
    assert r.returncode == 0, r.stderr
    result = json.loads(out.read_text())
    for key in (
        "config",
        "seed",
        "blocks_excavated",
        "power_consumed_pct",
        "robots_depleted",
        "detections",
        "robots",
        "tunnel_depth_m",
        "version",
    ):
        assert key in result
    assert result["config"]["duration"] == 5.0 and result["seed"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]  # no temp file left


def _agents_of(run_id: str) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"robot_agent" in cmd and run_id.encode() in cmd:
                pids.append(int(d.name))
    return pids


@pytest.mark.slow
def test_multiprocess_run_leaves_no_process_behind(tmp_path, run_id):
    out = tmp_path / "r.json"
    r = _run("run", "--duration", "3", "--run-id", run_id, "--out", str(out), "-q")
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["config"]["run_id"] == run_id
    assert _agents_of(run_id) == []


@pytest.mark.slow
def test_ctrl_c_stops_everything(tmp_path, run_id):
    out = tmp_path / "r.json"
    p = subprocess.Popen(
        [*CLI, "run", "--duration", "900", "--run-id", run_id, "--out", str(out), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.monotonic() + 60
    while len(_agents_of(run_id)) < 5 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(_agents_of(run_id)) == 5
    time.sleep(1.0)
    os.killpg(p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    p.wait(timeout=30)
    assert p.returncode == 130
    deadline = time.monotonic() + 10
    while _agents_of(run_id) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _agents_of(run_id) == []
    assert not out.exists()  # an interrupted run writes no (partial) result


def test_a_run_that_ends_after_ctrl_c_was_lost_is_still_interrupted(tmp_path, monkeypatch):
    """Ctrl-C whose KeyboardInterrupt a native call swallowed (the loop then ends early, as if
    done): the run still exits 130 and writes no result (seen once in a loaded suite)."""
    from twin.launch import commands
    from twin.protocol import process

    out = tmp_path / "r.json"
    with pytest.raises(KeyboardInterrupt):
        process.interrupt()  # what the SIGINT handler does
    try:
        assert process.interrupted()
        argv = ["run", "--in-process", "--transport", "direct", "--duration", "0.5", "-q"]
        assert commands.main([*argv, "--out", str(out)]) == 130
        assert not out.exists()
    finally:
        monkeypatch.setattr(process, "_interrupted", False)
    assert commands.main([*argv, "--out", str(out)]) == 0 and out.exists()


def test_shipped_single_host_configs_load():
    from twin.protocol.transport import zenoh_config

    root = Path(__file__).resolve().parents[3] / "deploy" / "single-host"
    world = zenoh_config(config_file=root / "world.json5")
    client = zenoh_config(config_file=root / "client.json5")
    assert world.get_json("mode") == '"router"'
    assert client.get_json("mode") == '"client"'
    assert "127.0.0.1" in world.get_json("listen/endpoints")
    assert world.get_json("scouting/multicast/enabled") == "false"


def test_every_flag_says_what_it_is():
    """Help beyond a range and a default (issue 16): each option and argument of every
    command has a description, and the top-level help is plain text."""
    import argparse
    import re

    from twin.launch.commands import build_parser

    p = build_parser()
    sub = p._subparsers._group_actions[0].choices
    bare = []
    for name, parser in [("swarm-twin", p), *sub.items()]:
        for a in parser._actions:
            if isinstance(
                a, argparse._HelpAction | argparse._VersionAction | argparse._SubParsersAction
            ):
                continue
            text = (a.help or "").strip()
            if not text or re.fullmatch(r"\(default:[^)]*\)|\[[^]]*\]( \(default:[^)]*\))?", text):
                bare.append(f"{name} {'/'.join(a.option_strings) or a.dest}: {text!r}")
    assert not bare, bare
    assert "``" not in p.format_help()


def test_a_runs_pace_leaves_out_the_wait_for_its_agents(monkeypatch, capsys):
    """Issue 12: after a long start-up the progress line read "0.0x real time, ETA 24179 s";
    the pace is measured from the run's first report."""
    import twin.launch.run_progress as run_progress

    wall = [0.0]
    monkeypatch.setattr(run_progress.time, "monotonic", lambda: wall[0])
    show = run_progress.run_progress(quiet=False)
    wall[0] = 120.0  # two minutes waiting for agents
    show(1.0, 900.0)
    wall[0] = 121.0
    show(100.0, 900.0)  # 99 simulated seconds in one wall second
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].endswith("started")
    assert "99.0x real time" in lines[1] and "ETA     8 s" in lines[1], lines


def test_up_services_robots_by_itself_unless_told_otherwise():
    """Issue 17: in operator mode, the old default, all five robots sat in the queue within
    164 s of a fresh start; a first run must keep digging with nobody at the controls."""
    from twin.launch.commands import build_parser

    assert build_parser().parse_args(["up"]).maintenance == "auto"
    assert build_parser().parse_args(["up", "--maintenance", "operator"]).maintenance == "operator"


def test_agents_are_grouped_into_processes_of_consecutive_robots():
    from twin.launch.runner import agent_groups, agents_command
    from twin.protocol.config import RunConfig

    assert agent_groups(5) == [[1], [2], [3], [4], [5]]
    assert agent_groups(5, 3) == [[1, 2, 3], [4, 5]]
    assert agent_groups(4, 10) == [[1, 2, 3, 4]]
    with pytest.raises(ValueError, match="at least 1"):
        agent_groups(5, 0)
    config = RunConfig(run_id="g")
    one = agents_command([2], config, "tcp/127.0.0.1:1", None)
    assert one[one.index("--id") + 1] == "2" and "--ids" not in one
    many = agents_command([4, 5], config, "tcp/127.0.0.1:1", "p/@v1")
    assert many[many.index("--ids") + 1] == "4,5" and "--id" not in many
    assert many[many.index("--prefix") + 1] == "p/@v1"


@pytest.mark.parametrize(
    "text, ids",
    [("3", [3]), ("1-4", [1, 2, 3, 4]), ("5,1-2,2", [1, 2, 5]), (" 7 , 9-9", [7, 9])],
)
def test_robot_id_lists(text, ids):
    from twin.protocol.args import robot_ids

    assert robot_ids(text) == ids


@pytest.mark.parametrize("text", ["", "0", "3-1", "1-", "a", "1,,2", "1-1001", "-3"])
def test_bad_robot_id_lists_say_the_form_and_the_range(text):
    import argparse

    from twin.protocol.args import robot_ids

    with pytest.raises(argparse.ArgumentTypeError, match=r"robot ids in \[1, \d+\] like 1-10,12"):
        robot_ids(text)


def test_agents_per_process_flag_range():
    from twin.launch.cli import build_parser

    p = build_parser()
    assert p.parse_args(["run"]).agents_per_process == 1
    assert p.parse_args(["up", "--agents-per-process", "10"]).agents_per_process == 10
    with pytest.raises(SystemExit):
        p.parse_args(["run", "--agents-per-process", "0"])
