"""``swarm-twin campaign``: a grid of runs from a small TOML file (:mod:`twin.experiments.plan`),
run in worker processes, resumable (:mod:`twin.experiments.runs`).

At the end ``DIR/runs.csv`` holds one row per run: every config field, every metric;
``DIR/figures/`` the paper's plots (PNG and SVG) and ``DIR/report.md`` the paper's outcomes
against ours (``twin.experiments.report``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from twin.experiments.plan import Campaign, CampaignError, load_named
from twin.experiments.runs import SchedulerError, connect, pending_runs, run_campaign


def main(
    path: str | None,
    out_dir: str | None,
    workers: int,
    scheduler: str | None = None,
    report_only: str | None = None,
    connect_timeout: float = 10.0,
    retry_failed: bool = False,
) -> int:
    from twin.experiments import report

    if report_only is not None:
        return report.main(report_only, path and _named_or_none(path))
    assert path is not None and out_dir is not None
    try:
        campaign = load_named(path)
    except OSError as e:
        print(f"swarm-twin campaign: cannot read {path}: {e.strerror}", file=sys.stderr)
        return 2
    except CampaignError as e:
        print(f"swarm-twin campaign: {path}: {e}", file=sys.stderr)
        return 2
    if retry_failed:
        for c in campaign.runs:
            (Path(out_dir) / "runs" / f"{c.digest()}.failed.json").unlink(missing_ok=True)
    todo = len(pending_runs(campaign, out_dir))
    print(
        f"campaign {campaign.name}: {len(campaign.runs)} runs, "
        f"{len(campaign.runs) - todo} stored, {todo} to run -> {out_dir}",
        file=sys.stderr,
    )
    try:
        rows = _run(campaign, out_dir, workers, scheduler, connect_timeout)
    except SchedulerError as e:
        print(f"swarm-twin campaign: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        done = len(campaign.runs) - len(pending_runs(campaign, out_dir))
        print(
            f"\ninterrupted: {done} of {len(campaign.runs)} runs stored in {out_dir}; "
            f"the same command resumes",
            file=sys.stderr,
        )
        return 130
    failed = sum(r["status"] != "ok" for r in rows)
    written = report.write(out_dir, campaign.name)
    print(
        f"{len(rows) - failed} runs ok, {failed} failed; table: {Path(out_dir) / 'runs.csv'}; "
        f"report: {written}"
    )
    return 0 if failed == 0 else 1


def _run(
    campaign: Campaign,
    out_dir: str,
    workers: int,
    scheduler: str | None,
    connect_timeout: float,
) -> list[dict]:
    """The campaign's pending runs, on local workers or on a Dask scheduler."""
    if not scheduler:
        return run_campaign(campaign, out_dir, workers)
    client = connect(scheduler, connect_timeout)
    try:
        # pure=False: a retried run is a new task, not the cached failure
        return run_campaign(
            campaign,
            out_dir,
            workers,
            executor=client.get_executor(pure=False),
            where=f"dask scheduler {scheduler}",
        )
    finally:
        client.close()


def _named_or_none(path: str) -> Campaign | None:
    try:
        return load_named(path)
    except (OSError, CampaignError) as e:
        raise SystemExit(f"swarm-twin campaign: {path}: {e}") from None
