"""``twin.experiments.runs.code_version``: the commit and model version a results page names."""

from __future__ import annotations

import subprocess
from pathlib import Path

from twin.experiments import runs
from twin.protocol import params


def test_code_version_names_the_commit_and_the_model():
    text = runs.code_version()
    assert text.endswith(f", model version {params.MODEL_VERSION}")
    head = subprocess.run(
        ["git", "rev-parse", "--short=12", "HEAD"],
        capture_output=True,
        text=True,
        cwd=Path(runs.__file__).resolve().parent,
    ).stdout.strip()
    if head:  # (a checkout; an installed copy says "unknown commit")
        assert text.startswith(head)


def test_code_version_never_takes_the_checkouts_index_lock(monkeypatch):
    # `git status` refreshes the index under .git/index.lock unless told not to; a campaign
    # killed meanwhile left that lock in the user's checkout and blocked their next commit
    calls = []
    real = subprocess.run

    def spy(argv, **kw):
        calls.append(argv)
        return real(argv, **kw)

    monkeypatch.setattr(subprocess, "run", spy)
    runs.code_version()
    status = [a for a in calls if "status" in a]
    assert status and all("--no-optional-locks" in a for a in status)
