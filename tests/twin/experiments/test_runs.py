"""``twin.experiments.runs.code_version``: the commit and model version a results page names."""

from __future__ import annotations

import subprocess
from pathlib import Path

from twin.experiments import runs
from twin.protocol import params


def _git(root: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


def _checkout(tmp_path: Path) -> Path:
    """A git checkout with the model's two packages, committed."""
    root = tmp_path / "checkout"
    for pkg in ("twin", "robot_agent"):
        (root / pkg).mkdir(parents=True)
        (root / pkg / "model.py").write_text("X = 1\n")
    (root / "README.md").write_text("docs\n")
    _git(root, "init", "-q")
    _git(root, "add", "-A")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "model")
    return root


def test_the_package_runs_from_its_checkout():
    assert (runs.CHECKOUT / "twin" / "experiments" / "runs.py").is_file()


def test_code_version_names_the_commit_and_the_model(tmp_path):
    root = _checkout(tmp_path)
    head = _git(root, "rev-parse", "--short=12", "HEAD")
    assert runs.code_version(root) == f"{head}, model version {params.MODEL_VERSION}"


def test_uncommitted_model_code_is_dirty_and_docs_are_not(tmp_path):
    root = _checkout(tmp_path)
    head = _git(root, "rev-parse", "--short=12", "HEAD")
    (root / "README.md").write_text("more docs\n")
    assert runs.code_version(root).startswith(f"{head}, ")  # docs do not make runs
    (root / "robot_agent" / "model.py").write_text("X = 2\n")
    assert runs.code_version(root).startswith(f"{head}-dirty, ")
    _git(root, "checkout", "--", "robot_agent")
    (root / "twin" / "new.py").write_text("Y = 1\n")  # untracked model code counts too
    assert runs.code_version(root).startswith(f"{head}-dirty, ")


def test_outside_a_checkout_the_commit_is_unknown(tmp_path):
    assert runs.code_version(tmp_path).startswith("unknown commit, ")


def test_code_version_never_takes_the_checkouts_index_lock(tmp_path, monkeypatch):
    # `git status` refreshes the index under .git/index.lock unless told not to; a campaign
    # killed meanwhile left that lock in the user's checkout and blocked their next commit
    root = _checkout(tmp_path)
    calls = []
    real = subprocess.run

    def spy(argv, **kw):
        calls.append(argv)
        return real(argv, **kw)

    monkeypatch.setattr(subprocess, "run", spy)
    runs.code_version(root)
    status = [a for a in calls if "status" in a]
    assert status and all("--no-optional-locks" in a for a in status)
