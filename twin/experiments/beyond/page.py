"""``docs/results/beyond.md``: beyond the paper (issue 6), from the stored runs of its campaigns.

    swarm-twin beyond [--results docs/results/beyond] [--out docs/results/beyond.md]

Reads whatever exists of

- ``RESULTS/detectors/runs/*.json`` (``campaigns/detectors.toml``): items 1-3, the reactive
  baseline, periodic self-diagnosis and the trend predictor against the paper's PFDDR;
- ``RESULTS/scaling/runs/*.json`` (``campaigns/scaling.toml``): item 4, swarm size;
- ``RESULTS/rtf.json`` (``python -m bench.scaling --out``): the twin's real-time factor against
  swarm size, ``{"host": ..., "runs": [{"robots": n, "mode": "direct"|"lockstep"|"realtime"|
  "realtime-1x", "clock": ..., "rtf": x, "keeps_up": bool (realtime modes)}, ...]}`` (a
  ``"rows"`` list, or rows without ``mode``, keyed by ``clock``, are read too), and the
  benchmark's ``RESULTS/rtf.png`` beside it if present;

and writes the page (atomically) with its tables, its PNG figures under ``RESULTS/figures/`` and
a list of what is missing and the command that makes it. It runs nothing. Runs stored before a
field existed (``repaired_t``, ``localisation_losses``, ``comm_chain_breaks``) show ``-`` there.

This module is the entry point (``build``, ``write``, ``main``) that puts the page together: the
inputs are read by ``beyond_read``, the numbers (and how the statistics are taken) are
``beyond_stats``, the sections ``beyond_sections``, the figures ``beyond_plots``, and the page's
frame and tables ``beyond_markdown``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from twin.experiments.beyond.conjecture import AREA_CMD, section_conjecture
from twin.experiments.beyond.markdown import DETECTORS_CMD, PAGE_CMD, RTF_CMD, SCALING_CMD, Page
from twin.experiments.beyond.markdown import fmt as fmt
from twin.experiments.beyond.read import read_runs
from twin.experiments.beyond.scaling import section_scaling
from twin.experiments.beyond.sections import section_detectors
from twin.experiments.beyond.stats import CONTROL as CONTROL
from twin.experiments.beyond.stats import MEDIAN as MEDIAN
from twin.experiments.beyond.stats import REACTIVE as REACTIVE
from twin.experiments.beyond.stats import TREND as TREND
from twin.experiments.beyond.stats import Target as Target
from twin.experiments.beyond.stats import by_arm as by_arm
from twin.experiments.beyond.stats import false_alarms as false_alarms
from twin.experiments.beyond.stats import repair_delays as repair_delays
from twin.experiments.beyond.stats import run_mean_dc as run_mean_dc
from twin.experiments.beyond.stats import share_below as share_below
from twin.experiments.beyond.stats import targets as targets
from twin.experiments.beyond.stats import unrepaired as unrepaired
from twin.experiments.files import atomic_write_bytes


def made_by(campaign_dir: Path) -> tuple[str, bool]:
    """Which code made a campaign's stored runs (its ``campaign.json`` sessions), and whether
    that is the current model version: runs of an older model describe another twin."""
    from twin.experiments.runs import recorded_sessions
    from twin.protocol import params

    codes = sorted(
        {
            str(x["code"])
            for x in recorded_sessions(campaign_dir)
            if x.get("executed") and x.get("code")
        }
    )
    if not codes:
        return "code not recorded (before model version 2)", False
    current = f"model version {params.MODEL_VERSION}"
    return " and ".join(codes), all(c.endswith(current) for c in codes)


def build(results: str | Path, out: str | Path) -> tuple[str, list[str]]:
    """The page's markdown (figures written on the way) and the list of what is missing."""
    results, out = Path(results), Path(out)
    page = Page(results, out)
    read = {
        name: read_runs(results / name / "runs") for name in ("detectors", "scaling", "sensor_area")
    }
    stored = {name: runs for name, (runs, _) in read.items()}
    det_runs, sc_runs, area_runs = stored["detectors"], stored["scaling"], stored["sensor_area"]
    if det_runs:
        section_detectors(page, det_runs)
    else:
        page.lines += ["", "## 1-3. Detectors", "", "_No detector runs yet._"]
        page.missing.insert(
            0,
            f"detectors (items 1-3): no runs in "
            f"`{(results / 'detectors' / 'runs').as_posix()}` "
            f"(`{page.cmd(DETECTORS_CMD)}`)",
        )
    section_scaling(page, sc_runs)
    section_conjecture(page, area_runs)
    made = {
        name: made_by(results / name) for name in stored if stored[name] or name != "sensor_area"
    }
    rerun = {"detectors": DETECTORS_CMD, "scaling": SCALING_CMD, "sensor_area": AREA_CMD}
    for name, (code, current) in made.items():
        if not current and stored[name]:
            page.missing.insert(
                0,
                f"**{name}: stale**, its runs were made by {code}, not the "
                f"current model: rerun it (`{page.cmd(rerun[name])}`)",
            )
    for name, (_, bad) in read.items():
        if bad:
            page.missing.append(
                f"{name}: {len(bad)} unreadable run files ({', '.join(bad[:5])}"
                f"{', ...' if len(bad) > 5 else ''})"
            )

    head = _head(page, made, {k: len(v) for k, v in stored.items()})
    head += ["", "## Headline", ""]
    head += [f"- {h}" for h in page.headline] or ["- _No results yet._"]
    head += ["", "## Missing", ""]
    head += [f"- {m}" for m in page.missing] or ["- Nothing: every part has its runs."]
    return "\n".join(head + page.lines) + "\n", page.missing


def _head(page: Page, made: dict[str, tuple[str, bool]], counts: dict[str, int]) -> list[str]:
    """The page's title, how to regenerate it, how to read it and which code made it."""
    return [
        "# Beyond the paper",
        "",
        "Issue 6: the reactive FDDR baseline the paper promises, periodic self-diagnosis, a "
        "better predictor, and scaling, side by side with the paper's PFDDR. Every option is "
        "selectable (`--detector`, `--diagnostics`); the paper's defaults are unchanged.",
        "",
        "Regenerate (each campaign resumes from what is stored):",
        "",
        "```",
        f"{page.cmd(DETECTORS_CMD)}   # items 1-3: {counts['detectors']} runs stored",
        f"{page.cmd(SCALING_CMD)}     # item 4: {counts['scaling']} runs stored",
        f"{page.cmd(AREA_CMD)}     # the conjecture: {counts['sensor_area']} runs stored",
        f"{page.cmd(RTF_CMD)}   # item 4: real-time factor",
        f"{page.cmd(PAGE_CMD)}   # this page",
        "```",
        "",
        "Statistics: a ± b is mean ± sd over seeds (a single run: its value); per-subsystem "
        "figures are averaged within a run first; shares are pooled over every detection; "
        "dc at detection leaves out false alarms (true dc < 0.05), which are counted apart.",
        "",
        "Made by: " + "; ".join(f"{name}, {code}" for name, (code, _) in made.items()) + ".",
    ]


def write(results: str | Path, out: str | Path) -> list[str]:
    text, missing = build(results, out)
    atomic_write_bytes(out, text.encode())
    return missing


def main(results: str, out: str) -> int:
    missing = write(results, out)
    print(
        f"wrote {out}"
        + (f" ({len(missing)} parts missing, listed in the page)" if missing else ""),
        file=sys.stderr,
    )
    return 0
