"""Running a campaign's runs, resumably: local worker processes or a Dask cluster.

Each run is ``twin.experiments.lockstep.run_direct`` (the same world and agent code as
``swarm-twin run``). Every finished run is stored at once, atomically, as
``DIR/runs/<digest>.json``; a rerun skips what is stored. A run that fails is retried once, then
recorded in ``DIR/runs/<digest>.failed.json`` and the campaign goes on. At the end
``DIR/runs.csv`` holds one row per run: every config field, every metric. Runs go to local worker
processes, or with ``--scheduler tcp://HOST:PORT`` to a Dask distributed cluster (workers need
swarm-twin installed).
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import json
import os
import re
import statistics
import sys
import time
import traceback
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from twin.experiments import pool as W
from twin.experiments.files import atomic_write_bytes, write_result
from twin.experiments.plan import Campaign
from twin.experiments.progress import Progress
from twin.protocol.config import RunConfig


def _run_one(config_dict: dict[str, Any]) -> dict[str, Any]:
    from twin.experiments.lockstep import run_direct

    config = RunConfig.from_dict(config_dict)
    reports = W.REPORTS  # (a local worker's: ``twin.experiments.pool``)
    return run_direct(config, None if reports is None else W.reporter(reports, config.digest()))


METRICS = (
    "blocks_excavated",
    "power_consumed_pct",
    "robots_depleted",
    "tunnel_depth_m",
    "tunnel_max_depth_m",
    "mass_deposited",
)


def row(config: RunConfig, result: dict[str, Any] | None, status: str, error: str = "") -> dict:
    """One runs.csv row: every config field, every metric."""
    out: dict[str, Any] = {"digest": config.digest(), "status": status, **config.to_dict()}
    det = result["detections"] if result else []
    for k in METRICS:
        out[k] = result.get(k, "") if result else ""
    out["detections"] = len(det) if result else ""
    for sub in ("sensor", "motor", "excavation"):
        xs = [d["dc"] for d in det if d["subsystem"] == sub]
        out[f"detections_{sub}"] = len(xs) if result else ""
        out[f"mean_dc_{sub}"] = statistics.fmean(xs) if xs else ""
    out["false_alarms"] = sum(d["false_alarm"] for d in det) if result else ""
    # added after the first release: runs stored before them leave these empty
    for k in (
        "localisation_losses",
        "comm_chain_breaks",
        "deadlocks",
        "deadlocked_s",
        "unlocalised_stalls",
        "unlocalised_stalled_s",
        "immobile_stalls",
        "immobile_stalled_s",
        "stranded",
        "stranded_s",
    ):
        out[k] = result.get(k, "") if result else ""
    delays = [d["repaired_t"] - d["t"] for d in det if d.get("repaired_t") is not None]
    out["mean_repair_s"] = statistics.fmean(delays) if delays else ""
    out["error"] = error
    return out


def _abandon(pool: cf.Executor, futures: dict) -> None:
    """Stop at once: cancel what has not started, end local workers mid-run (their runs were not
    stored, so a resume does them; nothing stored is redone)."""
    for f in futures:
        f.cancel()
    if isinstance(pool, cf.ProcessPoolExecutor):
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)


def pending_runs(campaign: Campaign, out_dir: str | Path) -> list[RunConfig]:
    """The runs not yet stored (neither finished nor recorded as failed)."""
    store = Path(out_dir) / "runs"
    return [
        c
        for c in campaign.runs
        if not (store / f"{c.digest()}.json").is_file()
        and not (store / f"{c.digest()}.failed.json").is_file()
    ]


def _take_result(
    fut: cf.Future,
    config: RunConfig,
    digest: str,
    attempts: dict[str, int],
    pending: list[RunConfig],
    store: Path,
    session: dict,
    progress: Progress,
) -> None:
    """One finished run: its result stored, or retried once, or recorded as failed."""
    attempts[digest] += 1
    try:
        result = fut.result()
    except Exception as e:  # a crashed run or a killed worker
        # A broken local pool (a killed worker) fails every run it held, not
        # only the culprit: each is charged its one retry. A run recorded as
        # failed is tried again by `--retry-failed`.
        err = "".join(traceback.format_exception_only(type(e), e)).strip()
        if attempts[digest] < 2:
            progress.note(
                f"retrying {config.scenario} seed {config.seed} "
                f"({digest}): {err.splitlines()[-1][:160]}"
            )
            pending.append(config)
            return
        atomic_write_bytes(
            store / f"{digest}.failed.json",
            json.dumps({"config": config.to_dict(), "error": err}, indent=2).encode(),
        )
        session["failed"] += 1
        progress.update(False)
        return
    write_result(store / f"{digest}.json", result)
    session["executed"] += 1
    progress.update(True)


def _new_session(to_run: int, where: str) -> dict:
    """The record of one session of a campaign (``DIR/campaign.json``), before it runs."""
    return {
        "id": f"{time.time_ns()}-{os.getpid()}",
        "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "where": where,
        "to_run": to_run,
        "executed": 0,
        "failed": 0,
        "wall_s": 0.0,
        "interrupted": False,
        "code": code_version(),
    }


def run_campaign(
    campaign: Campaign,
    out_dir: str | Path,
    workers: int = 1,
    executor: cf.Executor | None = None,
    where: str = "",
) -> list[dict]:
    """Run every run not already stored; returns the runs.csv rows (also written).

    ``executor``: any ``concurrent.futures`` executor (a Dask ``ClientExecutor`` for a cluster);
    default: ``workers`` local processes. Every session (wall time, runs executed) is appended to
    ``DIR/campaign.json``, also when interrupted."""
    out = Path(out_dir)
    store = out / "runs"
    store.mkdir(parents=True, exist_ok=True)
    todo = pending_runs(campaign, out)
    progress = Progress(
        len(campaign.runs), len(campaign.runs) - len(todo), running_every_s=W.RUNNING_EVERY_S
    )
    attempts = {c.digest(): 0 for c in todo}
    by_digest = {c.digest(): c for c in todo}
    own = executor is None
    pending = list(todo)
    session = _new_session(
        len(todo), where or (f"{workers} local worker processes" if own else "executor")
    )
    t0 = time.monotonic()
    _record_session(campaign, out, session, start=True)
    try:
        while pending:
            pool, reports = (executor, None) if executor is not None else W.local_pool(workers)
            futures = {pool.submit(_run_one, c.to_dict()): c.digest() for c in pending}
            pending = []
            try:
                for fut in W.completed(futures, reports, progress, by_digest):
                    digest = futures[fut]
                    config = by_digest[digest]
                    _take_result(fut, config, digest, attempts, pending, store, session, progress)
            except BaseException:
                _abandon(pool, futures)
                raise
            finally:
                if own:
                    pool.shutdown(wait=True, cancel_futures=True)
                if reports is not None:
                    reports.close()
                    reports.cancel_join_thread()
    except KeyboardInterrupt:
        session["interrupted"] = True
        raise
    finally:
        progress.close()
        session["wall_s"] = round(time.monotonic() - t0, 3)
        _record_session(campaign, out, session)
    return collect(campaign, out)


#: ``git status`` of the model's code: uncommitted changes there make a session's code "-dirty"
_MODEL_STATUS = ("status", "--porcelain", "--", "twin", "robot_agent")


#: the checkout this package runs from (twin/experiments/runs.py: three levels up)
CHECKOUT = Path(__file__).resolve().parents[2]


def code_version(root: Path = CHECKOUT) -> str:
    """The code that runs a session: its git commit (``-dirty`` with uncommitted changes to the
    model's code, twin/ and robot_agent/, of the checkout ``root``) and the model's version, so
    that a results page names what made its runs."""
    import subprocess

    from twin.protocol import params

    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        # --no-optional-locks: status would otherwise take the index's lock to refresh it, and
        # a session killed meanwhile (a campaign's worker, this call's own timeout) leaves
        # .git/index.lock behind, which blocks every later git command in the user's checkout
        dirty = subprocess.run(
            ["git", "--no-optional-locks", "-C", str(root), *_MODEL_STATUS],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        head, dirty = "", ""
    commit = (head + ("-dirty" if dirty else "")) if head else "unknown commit"
    return f"{commit}, model version {params.MODEL_VERSION}"


def recorded_sessions(out: str | Path) -> list[dict]:
    """The sessions ``DIR/campaign.json`` records (none when it is missing or unreadable)."""
    try:
        meta = json.loads((Path(out) / "campaign.json").read_text())
        return [x for x in meta.get("sessions", []) if isinstance(x, dict)]
    except (OSError, ValueError, AttributeError):
        return []


def _record_session(campaign: Campaign, out: Path, session: dict, start: bool = False) -> None:
    """``DIR/campaign.json``: the campaign's name and size, and one entry per session."""
    path = out / "campaign.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        meta = {}
    sessions = [x for x in meta.get("sessions", []) if isinstance(x, dict)]
    if not start:
        sessions = [x for x in sessions if x.get("id") != session["id"]]
    sessions.append(dict(session))
    meta = {"name": campaign.name, "runs": len(campaign.runs), "sessions": sessions}
    atomic_write_bytes(path, (json.dumps(meta, indent=2) + "\n").encode())


def collect(campaign: Campaign, out: Path) -> list[dict]:
    """Read back every stored run and write runs.csv (atomically)."""
    store = out / "runs"
    rows = []
    for c in campaign.runs:
        done, failed = store / f"{c.digest()}.json", store / f"{c.digest()}.failed.json"
        if done.is_file():
            rows.append(row(c, json.loads(done.read_text()), "ok"))
        elif failed.is_file():
            rows.append(row(c, None, "failed", json.loads(failed.read_text())["error"]))
        else:
            rows.append(row(c, None, "missing"))
    buf = io.StringIO()
    writer = csv.DictWriter(
        buf, fieldnames=list(rows[0]) if rows else ["digest"], lineterminator="\n"
    )
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_bytes(out / "runs.csv", buf.getvalue().encode())
    return rows


_SCHEDULER = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):([0-9]{1,5})$")


def parse_scheduler(text: str) -> str:
    """A Dask scheduler address, ``tcp://HOST:PORT`` (or ``tls://``); ValueError otherwise."""
    m = _SCHEDULER.match(text)
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise ValueError(
            f"must be tcp://HOST:PORT (or tls://HOST:PORT), PORT in 1..65535, got {text!r}"
        )
    return text


class SchedulerError(RuntimeError):
    """The cluster cannot be used; the text says why and what to do."""


def _worker_version() -> str:
    import twin

    return twin.__version__


def connect(address: str, timeout: float = 10.0):
    """A Dask client on ``address`` whose workers can run our runs, or SchedulerError."""
    try:
        from distributed import Client
    except ImportError:
        raise SchedulerError(
            "--scheduler needs dask's distributed package: pip install 'swarm-twin[cluster]'"
        ) from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise SchedulerError(
            f"--scheduler {address}: cannot connect within {timeout:g} s "
            f"({type(e).__name__}: {e}); is `dask scheduler` running "
            f"there?"
        ) from None
    from twin import __version__

    try:
        versions = client.run(_worker_version)
    except Exception as e:  # a worker that cannot unpickle twin.experiments.runs: no swarm-twin
        client.close()
        raise SchedulerError(
            f"--scheduler {address}: a worker cannot import swarm-twin "
            f"({type(e).__name__}: {e}); install it on every worker"
        ) from None
    wrong = {w: v for w, v in versions.items() if v != __version__}
    if wrong:
        client.close()
        raise SchedulerError(
            f"--scheduler {address}: workers run other swarm-twin versions "
            f"({wrong}; here {__version__})"
        )
    if not versions:
        print(f"  no workers on {address} yet: runs start when workers join", file=sys.stderr)
    return client
