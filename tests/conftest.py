"""Shared fixtures: short runs, unique run ids, zenoh sessions on explicit loopback endpoints."""

from __future__ import annotations

import itertools
import os

import pytest
import zenoh

from twin.config import RunConfig
from twin.transport import free_tcp_endpoint, zenoh_config

_counter = itertools.count()


@pytest.fixture
def run_id() -> str:
    """A run id no other test uses (processes of other tests never see our keys)."""
    return f"t{os.getpid()}-{next(_counter)}"


@pytest.fixture
def short_config(run_id) -> RunConfig:
    """5 robots, 12 simulated seconds: long enough for robots to leave the zone and talk."""
    return RunConfig(scenario="combined", seed=7, duration=12.0, run_id=run_id)


@pytest.fixture
def loopback_pair():
    """A router session listening on a fresh loopback port and a factory of client sessions."""
    endpoint = free_tcp_endpoint()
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
