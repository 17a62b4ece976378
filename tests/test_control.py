"""Route following and pose adjustment (Sec. 5.3) in closed loop on exact differential-drive kinematics."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.execution.control import (
    RouteCursor,
    adjust,
    aligned,
    reference,
    side_offset,
    track,
)


def _drive(pose, v, om, dt):
    x, y, th = pose
    return (x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + om * dt)


def test_reference_interpolates_positions_and_signed_speeds():
    rows = np.array([[0.0, 0.0, 0.0, 0.0], [2.0, 0.1, 0.0, 0.0], [4.0, 0.1, 0.0, math.pi / 2],
                     [6.0, 0.1, 0.1, math.pi / 2]])
    r = reference(rows, 1.0)
    assert (r.x, r.y, r.v, r.omega) == pytest.approx((0.05, 0.0, 0.05, 0.0))
    assert reference(rows, 3.0).omega == pytest.approx(math.pi / 4)
    r = reference(rows, -1.0)
    assert (r.x, r.v) == (0.0, 0.0)
    assert reference(rows, 5.0).v == pytest.approx(0.05)
    r = reference(rows, 9.0)
    assert (r.x, r.y, r.theta, r.v) == (0.1, 0.1, math.pi / 2, 0.0)


def test_reversing_along_a_route_is_followed():
    # drive forwards 10 cm, then back 10 cm with the heading held: the end is the start
    rows = np.array([[0.0, 0.0, 0.0, 0.0], [2.0, 0.1, 0.0, 0.0], [4.0, 0.0, 0.0, 0.0]])
    pose, dt = (0.003, -0.004, 0.05), 0.025
    for k in range(int(5.0 / dt)):
        v, om = track(pose, reference(rows, k * dt))
        pose = _drive(pose, v, om, dt)
    assert math.hypot(pose[0], pose[1]) < 1e-3 and abs(pose[2]) < 0.01


def test_tracking_removes_an_initial_error_on_a_straight_leg():
    rows = np.array([[0.0, 0.0, 0.0, 0.0], [8.0, 0.4, 0.0, 0.0]])
    pose, dt = (-0.01, 0.008, -0.1), 0.025
    errors = []
    for k in range(int(8.0 / dt)):
        ref = reference(rows, k * dt)
        errors.append(math.hypot(ref.x - pose[0], ref.y - pose[1]))
        v, om = track(pose, ref)
        pose = _drive(pose, v, om, dt)
    assert errors[0] > 0.012 and max(errors[-40:]) < 1e-3


def test_eq6_drives_y_and_theta_to_zero_at_their_rates():
    # Eq. 5-6 with K = diag(2, 1): y' decays like exp(-2 t), theta' like exp(-t)
    goal = (0.5, 0.2, 0.3)
    c, s = math.cos(goal[2]), math.sin(goal[2])
    yp0, thp0 = 0.006, 0.4
    pose = (goal[0] - s * yp0 - 0.1 * c, goal[1] + c * yp0 - 0.1 * s, goal[2] + thp0)
    dt, t_end = 0.001, 1.0
    for _ in range(int(t_end / dt)):
        v, om = adjust(pose, goal, "y")
        pose = _drive(pose, v, om, dt)
    done, _xp, yp, thp = aligned(pose, goal, "y", tol_offset=1e-3, tol_heading=0.2)
    assert yp == pytest.approx(yp0 * math.exp(-2 * t_end), rel=0.02)
    assert thp == pytest.approx(thp0 * math.exp(-t_end), rel=0.02)
    assert done


def test_the_left_right_counterpart_aligns_x_and_theta():
    goal = (0.0, 0.0, 0.0)
    pose = (0.008, 0.1, -0.3)
    for _ in range(4000):
        v, om = adjust(pose, goal, "x")
        pose = _drive(pose, v, om, 0.001)
    done, xp, _, thp = aligned(pose, goal, "x", tol_offset=5e-4, tol_heading=0.02)
    assert done and abs(xp) < 5e-4 and abs(thp) < 0.02


def test_adjust_rejects_an_unknown_axis():
    with pytest.raises(ValueError):
        adjust((0, 0, 0), (0, 0, 0), "z")


def test_clear_pose_adjustment_removes_y_without_closing_in_on_the_face():
    from smores_cli.execution.control import adjust_clear
    goal = (0.0, 0.0, 0.0)
    pose = (-0.10, 0.0095, -0.027)  # Eq. 6 alone would drive forwards, onto the face, with y' barely moving
    assert adjust(pose, goal, "y")[0] > 0
    xs = []
    for _ in range(int(20 / 0.025)):
        v, om = adjust_clear(pose, goal, "y", speed=0.02)
        v, om = max(-0.02, min(0.02, v)), max(-1.0, min(1.0, om))
        pose = _drive(pose, v, om, 0.025)
        xs.append(pose[0])
        if aligned(pose, goal, "y", tol_offset=0.003, tol_heading=0.02)[0]:
            break
    done, _xp, _yp, _thp = aligned(pose, goal, "y", tol_offset=0.003, tol_heading=0.02)
    assert done and max(xs) <= -0.10 + 1e-9  # it only ever backed away along its lane


W = 0.08
GOAL = (0.3, -0.2, 0.4)  # a TOP/BOTTOM dock: the lane runs along the goal's x axis, y' is lateral


def _at(goal, xp, yp, dth=0.0):
    """The world pose at (x', y', theta') in ``goal``'s frame."""
    c, s = math.cos(goal[2]), math.sin(goal[2])
    return (goal[0] + c * xp - s * yp, goal[1] + s * xp + c * yp, goal[2] + dth)


STAGE = _at(GOAL, 0.1, 0.0)[:2]


def test_side_offset_is_zero_without_walls_beside_the_lane():
    assert side_offset(GOAL, "y", STAGE, [], W) == 0.0
    # the parent at the end of the lane and a module two lanes away are no walls
    assert side_offset(GOAL, "y", STAGE, [_at(GOAL, -W, 0.0), _at(GOAL, 0.0, 2 * W)], W) == 0.0
    # nor is a module beside the lane's far end, past where the module sweeps
    assert side_offset(GOAL, "y", STAGE, [_at(GOAL, 0.1 + 1.2 * W, W)], W) == 0.0


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_side_offset_keeps_the_margin_from_a_wall_on_one_side(side):
    off = side_offset(GOAL, "y", STAGE, [_at(GOAL, 0.0, side * W)], W, margin=0.0015)
    assert off == pytest.approx(-side * 0.0015)
    # a wall pushed 1 mm into the lane asks for 1 mm more; a turned wall reaches further in
    assert side_offset(GOAL, "y", STAGE, [_at(GOAL, 0.05, side * (W - 0.001))], W, margin=0.0015) == \
        pytest.approx(-side * 0.0025)
    turned = side_offset(GOAL, "y", STAGE, [_at(GOAL, 0.0, side * W, math.radians(2))], W, margin=0.0015)
    assert abs(turned) == pytest.approx(0.0015 + W / 2 * (math.cos(math.radians(2)) + math.sin(math.radians(2)) - 1))


def test_side_offset_centres_between_two_walls_and_stays_within_its_limit():
    both = [_at(GOAL, 0.0, W + 0.002), _at(GOAL, 0.0, -W)]
    assert side_offset(GOAL, "y", STAGE, both, W, margin=0.0015) == pytest.approx(0.001)
    assert side_offset(GOAL, "y", STAGE, [_at(GOAL, 0.0, W - 0.02)], W, limit=0.004) == -0.004


def test_side_offset_of_a_left_right_dock_is_along_x():
    goal = (0.0, 0.0, 0.0)
    stage = (0.0, -0.1)  # a LEFT dock: the lane runs along y', x' is lateral
    assert side_offset(goal, "x", stage, [(W, -0.05, 0.0)], W, margin=0.001) == pytest.approx(-0.001)
    assert side_offset(goal, "y", stage, [(W, -0.05, 0.0)], W) == 0.0  # along y' it is no wall


@given(st.lists(st.tuples(st.floats(0, 5), st.floats(-1, 1), st.floats(-1, 1), st.floats(-4, 4)), min_size=1,
                max_size=8),
       st.lists(st.floats(-1, 7), min_size=1, max_size=30))
def test_a_route_cursor_gives_the_references_of_the_route(rows, times):
    rows = sorted(rows)  # non-decreasing times; equal times are zero-length segments
    route = np.array(rows, dtype=float)
    cursor = RouteCursor(route)
    for t in sorted(times) + times:  # forwards, then in any order
        a, b = cursor.at(t), reference(route, t)
        assert (a.x, a.y, a.theta, a.v, a.omega) == pytest.approx((b.x, b.y, b.theta, b.v, b.omega), abs=1e-9)


def test_a_route_cursor_knows_how_long_a_wait_lasts():
    """Rows at 0-2-3 s stand at the start, 3-4 s drive, 4-6 s wait, 6-7 s turn, then the route has ended."""
    route = np.array([[0, 0, 0, 0], [2, 0, 0, 0], [3, 0, 0, 0], [4, 1, 0, 0], [6, 1, 0, 0], [7, 1, 0, 1],
                      [9, 1, 0, 1]], dtype=float)
    cursor = RouteCursor(route)
    expect = {-1: 3, 0: 3, 2.5: 3, 3.5: 3.5, 4: 6, 5: 6, 6.5: 6.5, 7: math.inf, 9: math.inf, 10: math.inf}
    assert {t: cursor.still_until(t) for t in expect} == expect


@given(st.lists(st.tuples(st.integers(0, 20), st.integers(-2, 2), st.integers(-2, 2), st.integers(-2, 2)),
                min_size=1, max_size=10),
       st.floats(-1, 22))
def test_a_route_stands_still_until_its_cursor_says(rows, t):
    route = np.array(sorted(rows), dtype=float)
    cursor = RouteCursor(route)
    until = cursor.still_until(t)
    assert until >= t
    here = reference(route, t)
    for s in np.linspace(t, min(until, 25.0), 7)[:-1]:
        r = reference(route, s)
        assert (r.x, r.y, r.theta) == pytest.approx((here.x, here.y, here.theta), abs=1e-9)
