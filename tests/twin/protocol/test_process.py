"""The entry every process shares: exit codes, Ctrl-C where SIGINT was ignored, no traceback."""

import subprocess
import sys

import pytest


def _entry(body: str) -> subprocess.CompletedProcess:
    code = (
        "import os, signal, sys\n"
        "from twin.protocol.process import run_entry, terminate_as_interrupt\n"
        f"{body}\n"
        "run_entry(main, [])\n"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(
    "body, code",
    [
        ("def main(argv): return 3", 3),
        ("def main(argv): raise SystemExit(None)", 0),
        ("def main(argv): raise SystemExit('usage: bad')", 2),
        ("def main(argv): raise KeyboardInterrupt", 130),
    ],
)
def test_the_exit_code_is_mains(body, code):
    assert _entry(body).returncode == code


def test_ctrl_c_reaches_main_even_where_sigint_was_ignored():
    r = _entry(
        "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
        "def main(argv):\n"
        "    try:\n"
        "        os.kill(os.getpid(), signal.SIGINT); signal.pause()\n"
        "    except KeyboardInterrupt:\n"
        "        return 130\n"
        "    return 0"
    )
    assert r.returncode == 130 and "Traceback" not in r.stderr, r.stderr


def test_sigterm_takes_the_ctrl_c_path_and_a_late_one_prints_nothing():
    r = _entry(
        "def main(argv):\n"
        "    signal.signal(signal.SIGTERM, terminate_as_interrupt)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return 0"
    )
    assert r.returncode == 130 and "Traceback" not in r.stderr, r.stderr
