"""Shared fixtures: short runs, unique run ids, zenoh sessions on explicit loopback endpoints."""

from __future__ import annotations

import fcntl
import itertools
import os

import pytest
import zenoh

from tests import helpers
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_tcp_endpoint, unix_endpoint, zenoh_config

_counter = itertools.count()


def pytest_xdist_auto_num_workers(config) -> int | None:
    """``-n auto`` (the default, pyproject.toml): one worker more than the cores this process
    may use. The system tests spend about a third of their time waiting on real time (leases,
    partitions, a twin running at 4x, a browser's page), so a worker beyond the cores fills
    it: on this 2-core machine three workers ran the whole suite in 0.83-0.85 of the time of
    two, side by side (417 and 438 s against 513 and 514 s), and four were slower again (507
    s). ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still decides when it is set."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None  # xdist's own provider reads it
    return len(os.sched_getaffinity(0)) + 1


@pytest.fixture(scope="session")
def _machine_lock(tmp_path_factory):
    """The two lock files every test process of this run shares (xdist workers share the
    parent of their temporary directories): ``helpers.MACHINE_LOCK``."""
    with helpers.open_machine_locks(tmp_path_factory.getbasetemp().parent) as locks:
        yield locks


@pytest.fixture(scope="session", autouse=True)
def _loaded_machine(worker_id):
    """``SWARM_TWIN_TEST_LOAD=N``: the whole run under N CPU hogs (issue 18's flake hunt under
    load), started once, by the first worker."""
    hogs = int(os.environ.get("SWARM_TWIN_TEST_LOAD", "0") or 0)
    if hogs <= 0 or worker_id not in ("master", "gw0"):
        yield
        return
    with helpers.cpu_hogs(hogs, seconds=4 * 3600.0):
        yield


@pytest.fixture(autouse=True)
def _share_the_machine(_machine_lock):
    """Every test shares the machine; one that loads it (``helpers.cpu_load``) takes it alone,
    so the hogs it starts disturb no test of another worker."""
    helpers.share_machine(_machine_lock)
    helpers.MACHINE_LOCK[0] = _machine_lock
    try:
        yield
    finally:
        helpers.MACHINE_LOCK[0] = None
        fcntl.flock(_machine_lock[0], fcntl.LOCK_UN)


@pytest.fixture
def run_id() -> str:
    """A run id no other test uses (processes of other tests never see our keys)."""
    return f"t{os.getpid()}-{next(_counter)}"


@pytest.fixture
def short_config(run_id) -> RunConfig:
    """5 robots, 12 simulated seconds: long enough for robots to leave the zone and talk."""
    return RunConfig(scenario="combined", seed=7, duration=12.0, run_id=run_id)


@pytest.fixture(params=["tcp", "unixsock"])
def loopback_pair(request, tmp_path):
    """A router session on a fresh loopback TCP port or unix socket, and a client factory."""
    endpoint = free_tcp_endpoint() if request.param == "tcp" else unix_endpoint(str(tmp_path))
    router = zenoh.open(zenoh_config(mode="router", listen=[endpoint]))
    clients: list[zenoh.Session] = []

    def client() -> zenoh.Session:
        s = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        clients.append(s)
        return s

    yield router, client, endpoint
    for s in clients:
        s.close()
    router.close()
