"""Localisation through the range-and-bearing chain, fed with synthetic frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.localisation import FIX_TIMEOUT_STEPS, HOPS_CAP, ChainLocaliser
from twin.protocol import params as P
from twin.protocol.wire import Peer, SenseFrame


def frame(
    tick: int, heading: float = 0.0, rb=(), wheels=(0.0, 0.0), beacon_heard: bool = True
) -> SenseFrame:
    return SenseFrame(
        tick,
        tick * P.DT,
        1,
        True,
        [1.0] * 7,
        heading,
        list(wheels),
        1.0,
        0.0,
        False,
        False,
        [0.0, 0.0, P.SENSING_POWER, 0.0],
        [list(e) for e in rb],
        False,
        [],
        [],
        False,
        False,
        [],
        beacon_heard,
    )


def receipt(emitter: int, me, heading: float, other, noise=None) -> list:
    """Range and bearing of ``emitter`` at ``other`` seen from ``me`` (optionally noisy)."""
    dx, dy = other[0] - me[0], other[1] - me[1]
    r, b = math.hypot(dx, dy), math.atan2(dy, dx) - heading
    if noise is not None:
        r *= 1.0 + P.RB_RANGE_ERROR * noise.standard_normal()
        b += P.RB_BEARING_ERROR_RAD * noise.standard_normal()
    return [emitter, r, (b + math.pi) % (2.0 * math.pi) - math.pi]


def peer(robot: int, x: float, y: float, hops: int = 1, localised: bool = True, heard=(1,)) -> Peer:
    """A neighbour's peer message; by default it hears robot 1 (the link works both ways)."""
    return Peer(0, robot, x, y, 0.0, localised, hops, list(heard), "to_face", [], 1.0)


def test_exact_beacon_fixes_converge_to_truth():
    truth, heading = (1.0, -0.2), 0.3
    loc = ChainLocaliser(1, (-0.4, -0.8))  # starts believing it is at its home slot
    for k in range(300):
        loc.update(frame(k, heading, [receipt(0, truth, heading, P.BEACON_XY)]), {})
    assert loc.x == pytest.approx(truth[0], abs=1e-4)
    assert loc.y == pytest.approx(truth[1], abs=1e-4)
    assert loc.localised and loc.hops == 1
    assert loc.upstream_m == pytest.approx(math.hypot(*truth), abs=1e-3)


def test_odometry_and_noisy_fixes_track_a_moving_robot():
    rng = np.random.default_rng(0)
    x, y, heading, v = -0.15, -0.2, 0.0, 0.2
    loc = ChainLocaliser(1, (x, y))
    errors = []
    for k in range(1000):
        x += v * P.DT * math.cos(heading)  # the world moves along the previous heading
        y += v * P.DT * math.sin(heading)
        heading = 0.2 * math.sin(k / 100.0)
        rb = [receipt(0, (x, y), heading, P.BEACON_XY, rng)] if math.hypot(x, y) < P.D_MAX else []
        loc.update(frame(k, heading, rb, (v, v)), {})
        errors.append(math.hypot(loc.x - x, loc.y - y))
    assert max(errors) < 0.12
    assert float(np.mean(errors[100:])) < 0.05


def test_without_emitters_for_a_second_the_robot_knows_it_is_lost():
    loc = ChainLocaliser(1, (1.0, 0.0))
    loc.update(frame(0, 0.0, [receipt(0, (1.0, 0.0), 0.0, P.BEACON_XY)]), {})
    for k in range(1, FIX_TIMEOUT_STEPS):
        loc.update(frame(k), {})
        assert loc.localised
    loc.update(frame(FIX_TIMEOUT_STEPS), {})
    assert not loc.localised
    assert loc.hops == HOPS_CAP
    assert loc.upstream_m == math.inf
    loc.update(frame(FIX_TIMEOUT_STEPS + 1, 0.0, [receipt(0, (1.0, 0.0), 0.0, P.BEACON_XY)]), {})
    assert loc.localised and loc.hops == 1


def test_chain_through_a_localised_peer():
    me, heading = (3.0, 0.1), math.pi  # beyond the beacon's range, facing the entrance
    mate = (1.6, -0.2)
    loc = ChainLocaliser(1, (2.5, 0.0))
    peers = {2: peer(2, *mate, hops=1)}
    for k in range(300):
        loc.update(frame(k, heading, [receipt(2, me, heading, mate)]), peers)
    assert loc.x == pytest.approx(me[0], abs=1e-3)
    assert loc.y == pytest.approx(me[1], abs=1e-3)
    assert loc.localised and loc.hops == 2
    assert loc.heard == [2]


def test_unlocalised_peers_are_no_reference():
    me, mate = (3.0, 0.0), (1.6, 0.0)
    loc = ChainLocaliser(1, me)
    peers = {2: peer(2, *mate, hops=HOPS_CAP, localised=False)}
    for k in range(FIX_TIMEOUT_STEPS + 1):
        loc.update(frame(k, 0.0, [receipt(2, me, 0.0, mate)]), peers)
    assert not loc.localised
    assert 2 in loc.neighbours  # still heard: the spacing rule needs it


def test_peers_farther_from_the_beacon_are_not_used():
    """Loop safety: a reference must be nearer the reference point than my own estimate."""
    me, outer = (1.5, 0.0), (2.5, 0.0)
    loc = ChainLocaliser(1, me)
    peers = {2: peer(2, *outer, hops=1)}
    for k in range(FIX_TIMEOUT_STEPS + 1):
        loc.update(frame(k, 0.0, [receipt(2, me, 0.0, outer)]), peers)
    assert not loc.localised


def test_two_robots_that_lose_the_beacon_do_not_keep_each_other_localised():
    a_pos, b_pos = (2.0, -0.2), (2.6, 0.2)
    a, b = ChainLocaliser(1, a_pos), ChainLocaliser(2, b_pos)
    for k in range(3 * FIX_TIMEOUT_STEPS):
        beacon = k < 50  # a sees the beacon only for the first half second
        pa = Peer(k, 1, a.x, a.y, 0.0, a.localised, a.hops, [2], "to_face", [], 1.0)
        pb = Peer(k, 2, b.x, b.y, 0.0, b.localised, b.hops, [1], "to_face", [], 1.0)
        rb_a = [receipt(2, a_pos, 0.0, b_pos)]
        if beacon:
            rb_a.append(receipt(0, a_pos, 0.0, P.BEACON_XY))
        a.update(frame(k, 0.0, rb_a), {2: pb})
        b.update(frame(k, 0.0, [receipt(1, b_pos, 0.0, a_pos)]), {1: pa})
    assert not a.localised and not b.localised


def test_weights_prefer_near_references():
    me = (1.0, 0.0)
    loc = ChainLocaliser(1, me)
    # the beacon reading is biased by +0.5 m in range; a peer at 0.3 m is exact
    biased = receipt(0, me, 0.0, P.BEACON_XY)
    biased[1] += 0.5
    peers = {2: peer(2, 0.7, 0.0)}
    for k in range(300):
        loc.update(frame(k, 0.0, [biased, receipt(2, me, 0.0, (0.7, 0.0))]), peers)
    assert abs(loc.x - me[0]) < 0.1
    assert loc.hops == 1


# --- two-way links (RunConfig.fix_links = "two_way", the default) ------------------------------


def test_two_way_the_beacon_gives_a_fix_only_while_it_hears_the_robot():
    """The robot hears the beacon (2.5 m, never degraded) but its own faded emitter no longer
    reaches it: one way only, no fix; the one-way localiser keeps its fix from the same frames."""
    me = (1.8, 0.0)
    two, one = ChainLocaliser(1, me), ChainLocaliser(1, me, two_way=False)
    for k in range(FIX_TIMEOUT_STEPS + 1):
        f = frame(k, 0.0, [receipt(0, me, 0.0, P.BEACON_XY)], beacon_heard=False)
        two.update(f, {})
        one.update(f, {})
    assert not two.localised and two.hops == HOPS_CAP
    assert one.localised and one.hops == 1
    two.update(frame(FIX_TIMEOUT_STEPS + 1, 0.0, [receipt(0, me, 0.0, P.BEACON_XY)]), {})
    assert two.localised and two.hops == 1  # the beacon heard it again


def test_two_way_a_neighbour_that_does_not_hear_the_robot_is_no_reference():
    me, mate = (3.0, 0.0), (1.6, 0.0)
    deaf = {2: peer(2, *mate, heard=[])}  # its heard list does not name robot 1
    hears = {2: peer(2, *mate)}
    loc = ChainLocaliser(1, me)
    for k in range(FIX_TIMEOUT_STEPS + 1):
        loc.update(frame(k, 0.0, [receipt(2, me, 0.0, mate)], beacon_heard=False), deaf)
    assert not loc.localised
    assert 2 in loc.neighbours  # still heard: the spacing rule needs it
    loc.update(frame(FIX_TIMEOUT_STEPS + 1, 0.0, [receipt(2, me, 0.0, mate)]), hears)
    assert loc.localised and loc.hops == 2
