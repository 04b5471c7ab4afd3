"""The deadlock watch (twin.world.stalls) and its results fields."""

from twin.world.stalls import StallWatch


def _feed(w, t0, t1, watched, dt=0.1):
    t = t0
    while t <= t1 + 1e-9:
        w.observe(round(t, 6), watched(t) if callable(watched) else watched)
        t += dt


def test_a_robot_that_wants_to_move_and_stands_still_for_30_s_is_one_deadlock():
    w = StallWatch()
    _feed(w, 0.0, 40.0, {1: (1.0, 0.2), 2: (0.5, -0.2)})
    assert w.totals() == (1, 40.0)
    _feed(w, 40.1, 41.0, {})  # nobody wants to move any more: the window closes
    assert (w.count, round(w.total_s, 6)) == (1, 40.0)


def test_a_stall_shorter_than_30_s_is_not_a_deadlock():
    w = StallWatch()
    _feed(w, 0.0, 29.0, {1: (1.0, 0.2)})
    _feed(w, 29.1, 60.0, {})
    assert w.totals() == (0, 0.0)


def test_any_watched_robot_moving_more_than_5_cm_ends_the_window():
    w = StallWatch()
    # robot 2 creeps 1 cm a second: 5 cm after 5 s, so no window reaches 30 s
    _feed(w, 0.0, 100.0, lambda t: {1: (1.0, 0.2), 2: (0.5 + 0.01 * t, -0.2)})
    assert w.totals() == (0, 0.0)


def test_jitter_below_5_cm_does_not_end_the_window():
    w = StallWatch()
    _feed(w, 0.0, 35.0, lambda t: {1: (1.0 + 0.04 * ((int(t * 10) % 2) - 0.5), 0.2)})
    assert w.totals()[0] == 1


def test_robots_joining_the_stall_are_anchored_where_they_join():
    w = StallWatch()
    _feed(w, 0.0, 10.0, {1: (1.0, 0.2)})
    # robot 2 arrives from far away and stops: its arrival is not movement of the stall
    _feed(w, 10.1, 35.0, {1: (1.0, 0.2), 2: (3.0, 0.0)})
    assert w.totals() == (1, 35.0)
