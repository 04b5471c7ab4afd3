"""The beyond-the-paper page's inputs: stored run files and bench.scaling's ``rtf.json``,
read leniently (an unreadable file is reported or skipped, never raised)."""

from __future__ import annotations

import json
from pathlib import Path


def read_runs(runs_dir: Path) -> tuple[list[dict], list[str]]:
    """Every stored run of ``runs_dir`` (failed-run records aside) and the files not readable."""
    runs: list[dict] = []
    bad: list[str] = []
    if not runs_dir.is_dir():
        return runs, bad
    for path in sorted(runs_dir.glob("*.json")):
        if path.name.endswith(".failed.json"):
            continue
        try:
            run = json.loads(path.read_text())
        except (OSError, ValueError):
            bad.append(path.name)
            continue
        if isinstance(run, dict) and isinstance(run.get("config"), dict):
            runs.append(run)
        else:
            bad.append(path.name)
    return runs, bad


def read_rtf(path: Path) -> tuple[list[dict], str] | None:
    """bench.scaling's measurements: rows {robots, mode, rtf, keeps_up}, and the host line."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    rows = doc.get("runs", doc.get("rows"))
    if not isinstance(rows, list):
        return None
    ok = []
    for r in rows:
        try:
            mode = str(r.get("mode") or r["clock"])
            ok.append(
                {
                    "robots": int(r["robots"]),
                    "mode": mode,
                    "rtf": float(r["rtf"]),
                    "keeps_up": r.get("keeps_up"),
                }
            )
        except (AttributeError, KeyError, TypeError, ValueError):
            continue
    how = str(doc.get("host", ""))
    if isinstance(doc.get("duration_s"), int | float):
        how += f"; {doc['duration_s']:g} simulated s per run"
    if isinstance(doc.get("speed"), int | float):
        how += f"; `realtime` asked {doc['speed']:g}x"
    return (ok, how.strip("; ")) if ok else None
