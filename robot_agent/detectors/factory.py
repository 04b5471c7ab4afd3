"""Which fault detector an agent runs (``RunConfig.detector``).

Every detector has the interface of :class:`robot_agent.detectors.pfddr.Pfddr`, which the agent
calls:
``observe(frame, wheel_cmd_prev)`` each step, ``handshake(frame, peers)`` at peer ticks,
``serviced(subsystems, tick)`` when maintenance completes, and it exposes ``enabled``,
``flags`` (flagged subsystems in ``SUBSYSTEMS`` order: what the robot asks the world to
service), ``thresholds``, ``medians()`` and ``fill()`` for telemetry.

* ``median``: the paper's PFDDR (:mod:`robot_agent.detectors.pfddr`).
* ``reactive``: the paper's promised baseline, faults seen only as failures
  (:mod:`robot_agent.detectors.reactive`).
* ``trend``: degradation and its trend estimated from the same signals, maintenance scheduled
  from the prediction (:mod:`robot_agent.detectors.trend`).
"""

from __future__ import annotations

import importlib

from twin.protocol.config import RunConfig

_MODULES = {"median": ("robot_agent.detectors.pfddr", "Pfddr"),
            "reactive": ("robot_agent.detectors.reactive", "ReactiveFddr"),
            "trend": ("robot_agent.detectors.trend", "TrendPfddr")}  # fmt: skip


def make_detector(robot_id: int, config: RunConfig):
    """The detector ``config.detector`` names, for robot ``robot_id``."""
    module, cls = _MODULES[config.detector]
    return getattr(importlib.import_module(module), cls)(robot_id, config)
