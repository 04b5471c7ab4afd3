"""Campaigns: a grid of runs from a small TOML file, run in worker processes, resumable.

    name = "motor-sweep"
    replicates = 10          # seeds derived from the campaign seed
    seed = 0                 # the campaign seed (default 0)
    [base]                   # any `swarm-twin run` option (RunConfig field)
    robots = 5
    duration = 900
    [grid]                   # every combination of these
    scenario = ["motor", "excavation"]
    faulty = [0, 1, 2, 3, 4, 5]
    pfddr = [true, false]

``grid`` may also be an array of tables (``[[grid]]``): the runs are then the union of each
table's combinations (each over ``[base]``), a configuration listed twice run once -- a design like
"controls with pfddr off, plus each detector with pfddr on" wastes no run. A top-level
``paired = ["detector", "pfddr"]`` leaves those fields out of the seed derivation: runs that differ
only in them share their world seed per replicate (paired comparisons, the same degradation
rates). Without ``paired`` seeds are derived as always.

Each run is ``twin.runner.run_direct`` (the same world and agent code as ``swarm-twin run``).
Its seed is derived from the campaign seed, its config and its replicate index, and written into
its config, so ``swarm-twin run`` with that config reproduces it alone. Every finished run is
stored at once, atomically, as ``DIR/runs/<digest>.json``; a rerun skips what is stored. A run
that fails is retried once, then recorded in ``DIR/runs/<digest>.failed.json`` and the campaign
goes on. At the end ``DIR/runs.csv`` holds one row per run: every config field, every metric;
``DIR/figures/`` the paper's plots (PNG and SVG) and ``DIR/report.md`` the paper's outcomes
against ours (``twin.report``). Runs go to local worker processes, or with ``--scheduler
tcp://HOST:PORT`` to a Dask distributed cluster (workers need swarm-twin installed).
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import hashlib
import io
import itertools
import json
import multiprocessing
import os
import re
import signal
import statistics
import sys
import time
import tomllib
import traceback
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from twin.config import _RULES, ConfigError, RunConfig
from twin.results import atomic_write_bytes, write_result

_TOP_KEYS = {"name", "replicates", "seed", "base", "grid", "paired"}


class CampaignError(ValueError):
    """A campaign file that cannot be run; the text names the key."""


@dataclass(frozen=True)
class Campaign:
    name: str
    runs: list[RunConfig]


def derive_seed(campaign_seed: int, config: RunConfig, replicate: int,
                paired: tuple[str, ...] = ()) -> int:
    """A run's seed from the campaign seed, its config (seed and the ``paired`` fields aside)
    and its replicate index."""
    fields = {**config.stable_dict(), "seed": None, "run_id": None}
    for k in paired:
        fields.pop(k, None)  # absent, not None: a later field at its default is absent too
    key = json.dumps(fields, sort_keys=True)
    h = hashlib.sha256(f"{campaign_seed}:{replicate}:{key}".encode()).hexdigest()
    return int(h[:15], 16)


def _options_text() -> str:
    return ", ".join(n for n in _RULES if n != "seed")


def _check_table(section: str, table: Any) -> None:
    if not isinstance(table, dict):
        raise CampaignError(f"{section}: must be a table")
    for k in table:
        if k not in _RULES or k == "seed":
            raise CampaignError(f"{section}.{k}: not a run option (options: {_options_text()})")


def _grid_tables(grid: Any) -> list[tuple[str, dict]]:
    """``[grid]`` or ``[[grid]]`` as (name for messages, table) pairs."""
    if isinstance(grid, dict):
        tables = [("grid", grid)]
    elif isinstance(grid, list) and grid:
        tables = [(f"grid[{i}]", t) for i, t in enumerate(grid, start=1)]
    else:
        raise CampaignError("grid: must be a table ([grid]) or a non-empty array of tables "
                            "([[grid]])")
    for section, table in tables:
        _check_table(section, table)
        for k, values in table.items():
            if not isinstance(values, list) or not values:
                raise CampaignError(f"{section}.{k}: must be a non-empty list")
    return tables


def _paired(doc: dict) -> tuple[str, ...]:
    paired = doc.get("paired", [])
    if not isinstance(paired, list) or not all(isinstance(k, str) for k in paired):
        raise CampaignError(f"paired: must be a list of run option names, got {paired!r}")
    for k in paired:
        if k not in _RULES or k in ("seed", "run_id"):
            raise CampaignError(f"paired: {k!r} is not a run option (options: "
                                f"{', '.join(n for n in _RULES if n not in ('seed', 'run_id'))})")
    return tuple(paired)


def load(text: str) -> Campaign:
    """Parse and expand a campaign file."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CampaignError(f"not valid TOML: {e}") from None
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise CampaignError(f"{unknown[0]}: unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    name = doc.get("name", "campaign")
    replicates = doc.get("replicates", 1)
    seed = doc.get("seed", 0)
    if type(replicates) is not int or not 1 <= replicates <= 10_000:
        raise CampaignError(f"replicates: must be an integer in [1, 10000], got {replicates!r}")
    if type(seed) is not int or seed < 0:
        raise CampaignError(f"seed: must be a non-negative integer, got {seed!r}")
    paired = _paired(doc)
    if "grid" not in doc and "base" not in doc:
        # an empty (or truncated) file must not quietly run one default 900 s experiment
        raise CampaignError("no runs: give a [base] table and/or [grid] tables of run options "
                            "(see campaigns/*.toml)")
    base = doc.get("base", {})
    _check_table("base", base)
    tables = _grid_tables(doc.get("grid", {}))
    several = isinstance(doc.get("grid"), list)  # one [grid] table expands exactly as it did
    configs: list[RunConfig] = []
    seen: set[str] = set()
    for section, grid in tables:
        keys = sorted(grid)
        for point in itertools.product(*(grid[k] for k in keys)):
            fields = {**base, **dict(zip(keys, point, strict=True)), "run_id": "campaign"}
            try:
                config = RunConfig.from_dict(fields)
            except (ConfigError, TypeError) as e:
                where = ", ".join(f"{k}={v!r}" for k, v in zip(keys, point, strict=True))
                label = "grid point" if section == "grid" else f"{section} point"
                raise CampaignError(f"{label} {where or '(base)'}: {e}") from None
            if several:
                # the same configuration from two tables is one run (seed not yet set: equal)
                if config.digest() in seen:
                    continue
                seen.add(config.digest())
            configs.append(config)
    runs = [config.replace(seed=derive_seed(seed, config, r, paired))
            for config in configs for r in range(replicates)]
    return Campaign(name=name, runs=runs)


PAPER = """
name = "paper-isolation"
replicates = 10
[base]
robots = 5
duration = 900
[grid]
scenario = ["sensor", "excavation", "motor"]
faulty = [0, 1, 2, 3, 4, 5]
pfddr = [false, true]
"""

PAPER_COMBINATION = """
name = "paper-combination"
replicates = 10
[base]
robots = 5
duration = 900
[grid]
scenario = ["combined"]
pfddr = [false, true]
"""


def paper() -> Campaign:
    """The paper's evaluation: faults in isolation (360 runs) and in combination (30 runs:
    ideal control, combined without and with PFDDR)."""
    iso = load(PAPER)
    combo = load(PAPER_COMBINATION)
    ideal = load(PAPER_COMBINATION.replace('["combined"]', '["ideal"]').replace(
        "pfddr = [false, true]", "pfddr = [false]"))
    return Campaign(name="paper", runs=iso.runs + ideal.runs + combo.runs)


def _run_one(config_dict: dict[str, Any]) -> dict[str, Any]:
    from twin.runner import run_direct

    return run_direct(RunConfig.from_dict(config_dict))


METRICS = ("blocks_excavated", "power_consumed_pct", "robots_depleted", "tunnel_depth_m",
           "tunnel_max_depth_m", "mass_deposited")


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
    for k in ("localisation_losses", "comm_chain_breaks", "deadlocks", "deadlocked_s",
              "unlocalised_stalls", "unlocalised_stalled_s", "immobile_stalls",
              "immobile_stalled_s", "stranded", "stranded_s"):
        out[k] = result.get(k, "") if result else ""
    delays = [d["repaired_t"] - d["t"] for d in det if d.get("repaired_t") is not None]
    out["mean_repair_s"] = statistics.fmean(delays) if delays else ""
    out["error"] = error
    return out


class Progress:
    """A progress line: runs done, failures, elapsed, ETA."""

    def __init__(self, total: int, already: int, stream=sys.stderr):
        self.total, self.done, self.failed = total, already, 0
        self.start, self.base, self.stream = time.monotonic(), already, stream

    def note(self, text: str) -> None:
        """A line above the bar (a retry, a failure)."""
        self.stream.write(f"\r  {text}\n")
        self.stream.flush()

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += not ok
        el = time.monotonic() - self.start
        rate = (self.done - self.base) / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        width = 30
        fill = int(width * self.done / max(1, self.total))
        end = "\n" if self.done == self.total else "\r"
        self.stream.write(f"  [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} runs"
                          f"  failed {self.failed}  elapsed {el:5.0f} s  ETA {eta:5.0f} s{end}")
        self.stream.flush()


def _ignore_sigint() -> None:
    # Ctrl-C is the campaign's to handle: a worker must not turn it into a failed run.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _local_pool(workers: int) -> cf.ProcessPoolExecutor:
    return cf.ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint,
                                  mp_context=multiprocessing.get_context("spawn"))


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
    return [c for c in campaign.runs if not (store / f"{c.digest()}.json").is_file()
            and not (store / f"{c.digest()}.failed.json").is_file()]


def run_campaign(campaign: Campaign, out_dir: str | Path, workers: int = 1,
                 executor: cf.Executor | None = None, where: str = "") -> list[dict]:
    """Run every run not already stored; returns the runs.csv rows (also written).

    ``executor``: any ``concurrent.futures`` executor (a Dask ``ClientExecutor`` for a cluster);
    default: ``workers`` local processes. Every session (wall time, runs executed) is appended to
    ``DIR/campaign.json``, also when interrupted."""
    out = Path(out_dir)
    store = out / "runs"
    store.mkdir(parents=True, exist_ok=True)
    todo = pending_runs(campaign, out)
    progress = Progress(len(campaign.runs), len(campaign.runs) - len(todo))
    attempts = {c.digest(): 0 for c in todo}
    by_digest = {c.digest(): c for c in todo}
    own = executor is None
    pending = list(todo)
    session = {"id": f"{time.time_ns()}-{os.getpid()}",
               "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
               "where": where or (f"{workers} local worker processes" if own else "executor"),
               "to_run": len(todo), "executed": 0, "failed": 0, "wall_s": 0.0,
               "interrupted": False, "code": code_version()}
    t0 = time.monotonic()
    _record_session(campaign, out, session, start=True)
    try:
        while pending:
            pool = executor or _local_pool(workers)
            futures = {pool.submit(_run_one, c.to_dict()): c.digest() for c in pending}
            pending = []
            try:
                for fut in cf.as_completed(futures):
                    digest = futures[fut]
                    config = by_digest[digest]
                    attempts[digest] += 1
                    try:
                        result = fut.result()
                    except Exception as e:  # a crashed run or a killed worker
                        # A broken local pool (a killed worker) fails every run it held, not
                        # only the culprit: each is charged its one retry. A run recorded as
                        # failed is tried again by `--retry-failed`.
                        err = "".join(traceback.format_exception_only(type(e), e)).strip()
                        if attempts[digest] < 2:
                            progress.note(f"retrying {config.scenario} seed {config.seed} "
                                          f"({digest}): {err.splitlines()[-1][:160]}")
                            pending.append(config)
                            continue
                        atomic_write_bytes(store / f"{digest}.failed.json", json.dumps(
                            {"config": config.to_dict(), "error": err}, indent=2).encode())
                        session["failed"] += 1
                        progress.update(False)
                        continue
                    write_result(store / f"{digest}.json", result)
                    session["executed"] += 1
                    progress.update(True)
            except BaseException:
                _abandon(pool, futures)
                raise
            finally:
                if own:
                    pool.shutdown(wait=True, cancel_futures=True)
    except KeyboardInterrupt:
        session["interrupted"] = True
        raise
    finally:
        session["wall_s"] = round(time.monotonic() - t0, 3)
        _record_session(campaign, out, session)
    return collect(campaign, out)


def code_version() -> str:
    """The code that runs a session: its git commit (``-dirty`` with uncommitted changes) and
    the model's version, so that a results page names what made its runs."""
    import subprocess

    from twin import params

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                "twin", "robot_agent"], capture_output=True, text=True,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        head, dirty = "", ""
    commit = (head + ("-dirty" if dirty else "")) if head else "unknown commit"
    return f"{commit}, model version {params.MODEL_VERSION}"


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
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["digest"],
                            lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_bytes(out / "runs.csv", buf.getvalue().encode())
    return rows


_SCHEDULER = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):([0-9]{1,5})$")


def parse_scheduler(text: str) -> str:
    """A Dask scheduler address, ``tcp://HOST:PORT`` (or ``tls://``); ValueError otherwise."""
    m = _SCHEDULER.match(text)
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise ValueError(f"must be tcp://HOST:PORT (or tls://HOST:PORT), PORT in 1..65535, "
                         f"got {text!r}")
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
        raise SchedulerError("--scheduler needs dask's distributed package: "
                             "pip install 'swarm-twin[cluster]'") from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise SchedulerError(f"--scheduler {address}: cannot connect within {timeout:g} s "
                             f"({type(e).__name__}: {e}); is `dask scheduler` running "
                             f"there?") from None
    from twin import __version__

    try:
        versions = client.run(_worker_version)
    except Exception as e:  # a worker that cannot unpickle twin.campaign has no swarm-twin
        client.close()
        raise SchedulerError(f"--scheduler {address}: a worker cannot import swarm-twin "
                             f"({type(e).__name__}: {e}); install it on every worker") from None
    wrong = {w: v for w, v in versions.items() if v != __version__}
    if wrong:
        client.close()
        raise SchedulerError(f"--scheduler {address}: workers run other swarm-twin versions "
                             f"({wrong}; here {__version__})")
    if not versions:
        print(f"  no workers on {address} yet: runs start when workers join", file=sys.stderr)
    return client


def load_named(path: str) -> Campaign:
    """``paper`` or a campaign file."""
    return paper() if path == "paper" else load(Path(path).read_text())


def main(path: str | None, out_dir: str | None, workers: int, scheduler: str | None = None,
         report_only: str | None = None, connect_timeout: float = 10.0,
         retry_failed: bool = False) -> int:
    from twin import report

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
    print(f"campaign {campaign.name}: {len(campaign.runs)} runs, "
          f"{len(campaign.runs) - todo} stored, {todo} to run -> {out_dir}", file=sys.stderr)
    client = None
    try:
        if scheduler:
            try:
                client = connect(scheduler, connect_timeout)
            except SchedulerError as e:
                print(f"swarm-twin campaign: {e}", file=sys.stderr)
                return 2
            # pure=False: a retried run is a new task, not the cached failure
            rows = run_campaign(campaign, out_dir, workers,
                                executor=client.get_executor(pure=False),
                                where=f"dask scheduler {scheduler}")
        else:
            rows = run_campaign(campaign, out_dir, workers)
    except KeyboardInterrupt:
        done = len(campaign.runs) - len(pending_runs(campaign, out_dir))
        print(f"\ninterrupted: {done} of {len(campaign.runs)} runs stored in {out_dir}; "
              f"the same command resumes", file=sys.stderr)
        return 130
    finally:
        if client is not None:
            client.close()
    failed = sum(r["status"] != "ok" for r in rows)
    written = report.write(out_dir, campaign.name)
    print(f"{len(rows) - failed} runs ok, {failed} failed; table: {Path(out_dir) / 'runs.csv'}; "
          f"report: {written}")
    return 0 if failed == 0 else 1


def _named_or_none(path: str) -> Campaign | None:
    try:
        return load_named(path)
    except (OSError, CampaignError) as e:
        raise SystemExit(f"swarm-twin campaign: {path}: {e}") from None
