"""Packaging: the twin runs on its runtime dependencies alone (``up`` needs no test extra),
and every runtime dependency has an upper bound on its major and a pin in constraints.txt."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEST_ONLY = ("pytest", "_pytest", "xdist", "hypothesis", "playwright", "distributed")

# a meta path finder that makes the test extras unimportable, then the runtime's entry points
_PROBE = f"""
import sys
class _NoTestExtras:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {TEST_ONLY!r}:
            raise ImportError(f"{{name}} is a test extra")
        return None
sys.meta_path.insert(0, _NoTestExtras())
for name in list(sys.modules):
    if name.split(".")[0] in {TEST_ONLY!r}:
        del sys.modules[name]
try:
    import pytest
    sys.exit("the blocker let pytest through")
except ImportError:
    pass
import dashboard.app, robot_agent.__main__, twin.launch.up, twin.launch.supervisor
import twin.experiments.campaign, twin.experiments.outcomes, twin.launch.record
from twin.launch.commands import main
sys.exit(main(["run", "--in-process", "--transport", "direct", "--duration", "0.5", "--quiet"]))
"""


def test_the_twin_runs_without_the_test_extras():
    r = subprocess.run(
        [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert r.returncode == 0, r.stderr
    assert "blocks_excavated=" in r.stdout, r.stdout


def _name(req: str) -> str:
    return re.split(r"[<>=!~\[ ;]", req, maxsplit=1)[0].lower()


def test_every_runtime_dependency_is_bounded_and_pinned():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[name.lower()] = version
    for req in project["dependencies"]:
        name = _name(req)
        assert "<" in req, f"{req}: no upper bound on its major"
        assert name in pins, f"{name} is not pinned in constraints.txt"
        upper = int(re.search(r"<\s*(\d+)", req).group(1))
        assert int(pins[name].split(".")[0]) < upper, f"{name}=={pins[name]} outside {req}"
