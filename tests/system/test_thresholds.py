"""PFDDR thresholds in whole runs: ideal runs raise no flag, motor faults are caught early.

Short full-swarm runs with the direct transport (same world and agent code as every mode).
The 900 s, 10-seed figures are in docs/results.md (``swarm-twin outcomes``).
"""

from __future__ import annotations

import pytest

from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig


@pytest.mark.parametrize("seed", [0, 1])
def test_ideal_runs_raise_no_fault_flag(seed):
    result = run_direct(RunConfig(scenario="ideal", seed=seed, duration=300.0))
    assert result["detections"] == []
    assert result["blocks_excavated"] > 0
    assert result["robots_depleted"] == 0


def test_motor_faults_are_mostly_caught_below_dc_0_3():
    # "Motor faults tend to be detected whilst dc < 0.3, but occasionally at much higher values"
    result = run_direct(RunConfig(scenario="motor", faulty=5, seed=2, duration=300.0))
    motor = [d for d in result["detections"] if d["subsystem"] == "motor"]
    assert len(motor) >= 5
    below = sum(d["dc"] < 0.3 for d in motor) / len(motor)
    assert below > 0.5, motor
    assert not any(d["false_alarm"] for d in motor)
    assert result["robots_depleted"] == 0


def test_sensor_faults_are_caught_by_the_handshake():
    result = run_direct(RunConfig(scenario="sensor", faulty=5, seed=3, duration=250.0))
    sensor = [d for d in result["detections"] if d["subsystem"] == "sensor"]
    assert sensor, "the handshake never flagged a degrading emitter"
    # every one on a degraded emitter: its range is below 2.5 m, and a neighbour beyond that
    # range is judged within 2 m on a distance measured with 10 % error (at dc 0.09: 2.17 m)
    assert not any(d["false_alarm"] for d in sensor) and all(d["dc"] > 0.0 for d in sensor)
    # about where the paper finds them ("an average dc_s of around 0.16")
    assert 0.1 < sum(d["dc"] for d in sensor) / len(sensor) < 0.25


def test_without_pfddr_motor_faults_kill_robots():
    # motors degrading four times the paper's rate: a robot runs out of charge within 240 s
    # (at the paper's rate it takes most of a 900 s run; docs/results/paper has those runs)
    result = run_direct(
        RunConfig(scenario="motor", faulty=5, pfddr=False, seed=2, duration=240.0, fault_rate=0.6)
    )
    assert result["detections"] == []
    assert result["robots_depleted"] >= 1


def test_with_pfddr_the_robot_flagged_at_the_deepest_face_gets_home():
    # docs/model.md, section 6 (model version 6): robot 1, flagged at the deepest face with
    # degraded motors and a block, entered the zone with 11 % and died 0.4 m short of its slot,
    # the farthest. Now its own draw tells it so and it charges in the aisle first.
    result = run_direct(
        RunConfig(scenario="motor", faulty=5, pfddr=True, seed=960294605432692897, duration=900.0)
    )
    assert result["robots_depleted"] == 0
    assert result["deadlocks"] == 0
    assert any(d["subsystem"] == "motor" and d["robot"] == 1 for d in result["detections"])
