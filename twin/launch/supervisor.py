"""``swarm-twin up --deploy FILE``: start and supervise the processes of one host (the deploy
file: :mod:`twin.launch.deploy`).

Each process is ``python -m twin.launch <kind> ...`` in its own process group (Ctrl-C reaches only
the supervisor, which then stops them in reverse order) and dies with the supervisor
(PR_SET_PDEATHSIG), so no process outlives it even if it is SIGKILLed. A process that crashes
(non-zero exit or a signal) is restarted after an exponential back-off; one that ends normally
(a world whose run ended, its agents) is not, unless ``restart = "always"``. Every start, exit
and restart is reported on stderr, and a summary when the supervisor stops.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from twin.launch.deploy import (
    DeployError,
    Deployment,
    ProcessSpec,
    load_deploy,
)


def _die_with_parent() -> None:  # in the child, between fork and exec
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def describe_exit(rc: int) -> str:
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return "exited normally" if rc == 0 else f"exited with code {rc}"


@dataclass
class Child:
    spec: ProcessSpec
    proc: subprocess.Popen | None = None
    started_at: float = 0.0
    restart_at: float | None = None  # monotonic time of the pending restart
    starts: int = 0
    failures: int = 0  # crashes in a row (reset once it stays up reset_after_s)
    last_exit: str = "-"


class Supervisor:
    """Starts the deployment's processes, restarts crashed ones, stops them all at the end."""

    def __init__(
        self, deployment: Deployment, *, log_level: str = "WARNING", out=None, poll_s: float = 0.05
    ):
        self.deployment = deployment
        self.policy = deployment.restart
        self.children = [Child(s) for s in deployment.processes]
        self.log_level = log_level
        self.out = out or sys.stderr
        self.poll_s = poll_s
        self._stopping = False

    def report(self, text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        print(f"[{stamp}] up: {text}", file=self.out, flush=True)

    def _env(self) -> dict[str, str]:
        root = str(Path(__file__).resolve().parent.parent)  # this checkout, wherever cwd is
        path = os.environ.get("PYTHONPATH")
        return dict(
            os.environ,
            SWARM_TWIN_LOG=self.log_level,
            PYTHONPATH=root + (os.pathsep + path if path else ""),
        )

    def _start(self, ch: Child) -> None:
        argv = [sys.executable, "-m", "twin.launch", "--log-level", self.log_level, *ch.spec.argv]
        linux = sys.platform.startswith("linux")
        ch.proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            env=self._env(),
            process_group=0,
            preexec_fn=_die_with_parent if linux else None,
        )
        ch.started_at = time.monotonic()
        ch.restart_at = None
        ch.starts += 1
        what = "restarted" if ch.starts > 1 else "started"
        self.report(
            f"{what} {ch.spec.name} (pid {ch.proc.pid}): swarm-twin {' '.join(ch.spec.argv)}"
        )

    def _exited(self, ch: Child, rc: int, now: float) -> None:
        up_s = now - ch.started_at
        ch.last_exit = describe_exit(rc)
        pid = ch.proc.pid if ch.proc else "?"
        ch.proc = None
        crashed = rc != 0
        again = ch.spec.restart == "always" or (crashed and ch.spec.restart == "on-failure")
        if not again or self._stopping:
            self.report(
                f"{ch.spec.name} (pid {pid}) {ch.last_exit} after {up_s:.1f} s; not restarted"
            )
            return
        if up_s >= self.policy.reset_after_s:
            ch.failures = 0
        ch.failures += 1 if crashed else 0
        delay = self.policy.delay(max(1, ch.failures))
        ch.restart_at = now + delay
        self.report(
            f"{ch.spec.name} (pid {pid}) {ch.last_exit} after {up_s:.1f} s; "
            f"restart in {delay:.2f} s (crash {ch.failures} in a row)"
        )

    def step(self) -> bool:
        """One supervision pass; False once nothing runs and nothing is due to restart."""
        now = time.monotonic()
        for ch in self.children:
            if ch.proc is not None:
                rc = ch.proc.poll()
                if rc is not None:
                    self._exited(ch, rc, now)
            if ch.proc is None and ch.restart_at is not None and now >= ch.restart_at:
                self._start(ch)
        return any(ch.proc is not None or ch.restart_at is not None for ch in self.children)

    def stop_all(self) -> None:
        """SIGTERM in reverse start order (agents before the world, the router last), then
        SIGKILL whatever outlives the grace period: no process is left behind."""
        self._stopping = True
        running = [(ch, ch.proc) for ch in reversed(self.children) if ch.proc is not None]
        for ch in self.children:
            ch.restart_at = None
        for _, proc in running:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.policy.stop_grace_s
        for ch, proc in running:
            try:
                rc = proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
                self.report(f"{ch.spec.name} (pid {proc.pid}) ignored SIGTERM; killed")
            self._exited(ch, rc, time.monotonic())

    def summary(self) -> str:
        lines = [f"summary of run {self.deployment.run_id!r}:"]
        for ch in self.children:
            lines.append(
                f"  {ch.spec.name:<16} starts {ch.starts:3d}  restarts "
                f"{max(0, ch.starts - 1):3d}  last: {ch.last_exit}"
            )
        return "\n".join(lines)

    def run(self) -> int:
        """Supervise until every process has ended for good, or until Ctrl-C / SIGTERM."""
        interrupted = False
        try:
            for ch in self.children:
                self._start(ch)
            while self.step():
                time.sleep(self.poll_s)
        except KeyboardInterrupt:
            interrupted = True
            self.report("stopping on request")
        finally:
            # a second Ctrl-C must not cut the clean-up short (the children would be orphaned
            # until PDEATHSIG reaches them)
            main_thread = threading.current_thread() is threading.main_thread()
            sigs = (signal.SIGINT, signal.SIGTERM) if main_thread else ()
            old = {s: signal.signal(s, signal.SIG_IGN) for s in sigs}
            try:
                self.stop_all()
            finally:
                for s, h in old.items():
                    signal.signal(s, h)
            print(self.summary(), file=self.out, flush=True)
        if interrupted:
            return 0
        return 0 if all(ch.last_exit in ("-", "exited normally") for ch in self.children) else 1


def main(path: str, log_level: str = "WARNING") -> int:
    try:
        deployment = load_deploy(path)
    except DeployError as e:
        print(f"swarm-twin up: {e}", file=sys.stderr)
        return 2
    return Supervisor(deployment, log_level=log_level).run()
