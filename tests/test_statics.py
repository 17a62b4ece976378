"""Statics of postures (smores_cli.core.statics) against hand calculations."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from smores_cli.core import (
    SMORES_EP,
    Connection,
    Dof,
    Face,
    InputError,
    JointAngles,
    Topology,
    box_penetration,
    clamp_at,
    forward_kinematics,
    ground_reactions,
    housings,
    self_collisions,
    settle,
    static_loads,
    support_margin,
    unfold,
    validate,
    working_pose,
)
from smores_cli.core.dofs import rotation, translation
from smores_cli.core.statics import below_floor, box_corners, floor_contacts
from smores_cli.io import load_topology

from .strategies import trees

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
W = 0.08
H = W / 2
MG = SMORES_EP.weight  # 0.44 kg * 9.81 m/s^2 = 4.3164 N
UP, DOWN = math.pi / 2, -math.pi / 2


def chain(n, joints=()):
    """Modules 0..n-1 in a line, i+1's BOTTOM on i's TOP, unfolded from 0."""
    conns = tuple(Connection(i + 1, Face.BOTTOM, i, Face.TOP) for i in range(n - 1))
    return unfold(Topology("chain", W, tuple(range(n)), conns, joints=tuple(joints)), root=0)


def joint(loads, module, dof):
    return next(j for j in loads if j.module == module and j.dof is dof)


def connection(loads, a):
    return next(c for c in loads if c.connection.a == a)


# --------------------------------------------------------------------------- boxes


def test_box_penetration_of_axis_aligned_cubes():
    a = np.eye(4)
    assert box_penetration(a, a, W)[0] == pytest.approx(W)
    assert box_penetration(a, translation(0.05, 0, 0), W)[0] == pytest.approx(W - 0.05)
    assert box_penetration(a, translation(W, 0, 0), W)[0] == pytest.approx(0.0, abs=1e-15)  # touching faces
    assert box_penetration(a, translation(0.1, 0.02, 0), W)[0] == pytest.approx(-0.02)


def test_box_penetration_of_a_cube_turned_45_degrees():
    """Along x the turned cube reaches h sqrt(2): at centre distance d the overlap is h (1 + sqrt 2) - d."""
    for d in (0.09, 0.1):
        b = translation(d, 0, 0) @ rotation("z", math.pi / 4)
        assert box_penetration(np.eye(4), b, W)[0] == pytest.approx(H * (1 + math.sqrt(2)) - d)
    # edge against edge, turned about two axes: the cross-product axes separate them
    b = translation(0.0, 0.0, 0.125) @ rotation("x", math.pi / 4) @ rotation("y", math.pi / 4)
    assert box_penetration(np.eye(4), b, W)[0] < 0


def test_a_folded_chain_collides_with_its_start():
    """0 up, 1 back, 2 down, 3 forward: module 4 lands where 0 stands (depth w), and 1-2, 2-3 only touch."""
    u = chain(5, [(i, JointAngles(tilt=UP)) for i in range(4)])
    p = forward_kinematics(u)
    assert np.allclose(p.frame(4)[:3, 3], p.frame(0)[:3, 3], atol=1e-12)
    hits = self_collisions(p)
    assert [(c.a, c.b) for c in hits] == [(0, 4)]
    assert hits[0].depth == pytest.approx(W)


def test_neighbours_across_a_tilt_are_exempt_and_flat_structures_do_not_collide():
    p = forward_kinematics(chain(3, [(1, JointAngles(tilt=0.6))]))
    assert self_collisions(p) == []
    for path in sorted(EXAMPLES.glob("*/topology.yaml")):
        u = validate(load_topology(str(path))[0])
        assert self_collisions(forward_kinematics(u, {})) == [], path


# --------------------------------------------------------------------------- floor and stability


def test_a_module_below_the_floor_lifts_the_structure_onto_it():
    """0's TOP tilted down: 1 would stand w under the floor; placed on the floor, 1 carries 0 on top of it."""
    p = forward_kinematics(chain(2, [(0, JointAngles(tilt=DOWN))]))
    assert below_floor(p) == [(1, pytest.approx(W))]
    placed, lift = settle(p)
    assert lift == pytest.approx(W) and below_floor(placed) == []
    assert list(floor_contacts(placed)) == [1]
    wp = working_pose(chain(2, [(0, JointAngles(tilt=DOWN))]))
    assert wp.contacts == (1,) and wp.lift == pytest.approx(W)
    assert wp.stable and wp.margin == pytest.approx(H)  # the centre of mass is over 1's middle
    # 0 rests on 1's BOTTOM... 1 pushes 0 up through the faces: compression, no pull, no bending
    c = wp.connection_loads[0]
    assert (c.pull, c.shear, c.bending) == (pytest.approx(0), pytest.approx(0, abs=1e-12), pytest.approx(0, abs=1e-12))
    assert wp.reactions == {1: pytest.approx(2 * MG)}


def test_support_margin_by_hand():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    margin, polygon = support_margin(square, [0.5, 0.5])
    assert margin == pytest.approx(0.5) and len(polygon) == 4
    assert support_margin(square, [0.9, 0.5])[0] == pytest.approx(0.1)
    assert support_margin(square, [2.0, 1.0])[0] == pytest.approx(-1.0)  # outside: minus the distance
    assert support_margin(square, [1.0, 0.3])[0] == pytest.approx(0.0, abs=1e-15)  # on the edge: not stable
    line = np.array([[0, 0], [2, 0], [1, 0]])
    assert support_margin(line, [1, 0])[0] == pytest.approx(0.0, abs=1e-15)
    assert support_margin(line, [1, 0.3])[0] == pytest.approx(-0.3)
    assert support_margin(np.array([[1.0, 1.0]]), [1.0, 4.0])[0] == pytest.approx(-3.0)


def test_a_raised_arm_without_counterweight_tips():
    """0 on the floor, 1 on it, four modules reaching out at 1.5 w: the centre of mass is far beyond 0's square."""
    wp = working_pose(chain(6, [(0, JointAngles(tilt=UP)), (1, JointAngles(tilt=DOWN))]))
    assert wp.contacts == (0,)
    com_x = W * (1 + 2 + 3 + 4) / 6
    assert wp.centre_of_mass[0] == pytest.approx(com_x)
    assert wp.margin == pytest.approx(-(com_x - H)) and not wp.stable


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*/topology.yaml")), ids=lambda p: p.parent.name)
def test_flat_structures_stand_on_every_module_and_carry_no_load(path):
    u = validate(load_topology(str(path))[0])
    wp = working_pose(u, {})
    assert wp.lift == 0.0 and wp.collisions == () and wp.stable
    assert set(wp.contacts) == set(u.topology.modules)
    assert all(r == pytest.approx(MG) for r in wp.reactions.values())  # each module its own weight
    assert max(j.torque for j in wp.joint_loads) < 1e-9
    assert max(max(c.pull, c.shear, c.bending, c.torsion) for c in wp.connection_loads) < 1e-9


# --------------------------------------------------------------------------- ground reactions


def assert_balances(points, forces, weight, centre):
    assert (forces >= -1e-12).all()
    assert forces.sum() == pytest.approx(weight)
    assert forces @ points == pytest.approx(weight * np.asarray(centre), abs=1e-12)


def test_ground_reactions_by_hand():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    f = ground_reactions(square, 4.0, [0.5, 0.5])
    assert f == pytest.approx([1.0] * 4)
    two = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert ground_reactions(two, 4.0, [0.25, 0.0]) == pytest.approx([3.0, 1.0])
    # a plane pressed into the floor: f = 1 + 0.6 (x - 1/2) on the four corners (sum f x = 4 * 0.65)
    f = ground_reactions(square, 4.0, [0.65, 0.5])
    assert f == pytest.approx([0.7, 1.3, 1.3, 0.7])
    assert_balances(square, f, 4.0, [0.65, 0.5])
    # rows at x = 0, 0.5, 1: the plane through all three would pull at x = 0 (-0.117 W), so x = 0 lifts off and
    # x = 0.5 and 1 share each row's W/2: f(0.5) + f(1) = W/2, 0.5 f(0.5) + f(1) = 0.95 W/2
    grid = np.array([[x, y] for y in (0.0, 1.0) for x in (0.0, 0.5, 1.0)])
    f = ground_reactions(grid, 4.0, [0.95, 0.5])
    assert f == pytest.approx([0.0, 0.2, 1.8, 0.0, 0.2, 1.8], abs=1e-9)
    assert_balances(grid, f, 4.0, [0.95, 0.5])


def test_ground_reactions_of_many_contacts_balance():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (40, 2))
    for centre in ([0.0, 0.0], [0.6, -0.3], [-0.7, 0.5]):
        if support_margin(pts, centre)[0] > 0:
            assert_balances(pts, ground_reactions(pts, 10.0, centre), 10.0, centre)


# --------------------------------------------------------------------------- loads


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_horizontal_cantilever_by_hand(n):
    """The arm of n modules at x_i = i w from 1's TILT axis, held by a clamp on 0.

    TILT of 1: sum m g x_i = m g w n (n + 1) / 2.  The EP-Face on 1's TOP (w/2 out):
    shear n m g, bending m g sum (x_i - w/2) = m g w n^2 / 2, no pull, no torsion.
    """
    u = chain(n + 2, [(0, JointAngles(tilt=UP)), (1, JointAngles(tilt=DOWN))])
    p = forward_kinematics(u)
    joints, conns = static_loads(p, clamp_at(p, 0))
    tilt = joint(joints, 1, Dof.TILT)
    assert tilt.torque == pytest.approx(MG * W * n * (n + 1) / 2)
    assert tilt.limit == 2.3 and tilt.overloaded == (MG * W * n * (n + 1) / 2 > 2.3)
    assert joint(joints, 1, Dof.PAN).torque == pytest.approx(0, abs=1e-12)  # the arm is along PAN's axis
    face = connection(conns, 2)  # 2's BOTTOM on 1's TOP
    assert face.shear == pytest.approx(n * MG)
    assert face.bending == pytest.approx(MG * W * n * n / 2)
    assert face.pull == pytest.approx(0, abs=1e-12) and face.torsion == pytest.approx(0, abs=1e-12)
    # the column below carries the arm and 1: at 0's TILT the same moment as at 1's (1 is on the axis)
    assert joint(joints, 0, Dof.TILT).torque == pytest.approx(MG * W * n * (n + 1) / 2)


def test_a_hanging_module_pulls_on_its_face():
    """Held by the top module of a column of two, the lower one hangs: pull m g, nothing else."""
    p = forward_kinematics(chain(2, [(0, JointAngles(tilt=UP))]))
    joints, (c,) = static_loads(p, clamp_at(p, 1))
    assert c.pull == pytest.approx(MG)
    assert (c.shear, c.bending, c.torsion) == (pytest.approx(0, abs=1e-12),) * 3
    assert joint(joints, 0, Dof.TILT).torque == pytest.approx(0, abs=1e-12)


def test_an_arm_raised_by_a_module_on_the_floor():
    """The overloaded-arm example: 0's TILT raises four modules 0.2 rad: torque m g w cos(0.2) (1+2+3+4)."""
    u = validate(load_topology(str(EXAMPLES / "overloaded-arm" / "topology.yaml"))[0])
    wp = working_pose(u)
    assert wp.stable and wp.collisions == () and wp.lift == 0.0
    assert wp.contacts == (0, 5, 6, 7, 8)  # the arm is in the air
    tilt = joint(wp.joint_loads, 0, Dof.TILT)
    assert tilt.torque == pytest.approx(MG * W * math.cos(0.2) * 10)
    assert tilt.overloaded
    # the EP-Face on 0's TOP: m g cos(0.2) sum (i w - w/2) = m g w cos(0.2) 8
    assert connection(wp.connection_loads, 1).bending == pytest.approx(MG * W * math.cos(0.2) * 8)
    over = wp.overloads()
    assert tilt in over and all(x.overloaded for x in over)
    assert [x.module for x in over if hasattr(x, "dof")] == [0, 5]


def test_the_mobile_manipulator_raises_its_arm_within_its_limits():
    u = validate(load_topology(str(EXAMPLES / "mobile-manipulator-working" / "topology.yaml"))[0])
    wp = working_pose(u)
    assert wp.stable and wp.collisions == () and wp.overloads() == []
    assert wp.contacts == (0, 1, 2, 3, 4)  # 5 and 6 stand on 4
    p = wp.posture
    assert np.allclose(p.frame(5)[:3, 3], [-W, 0, 1.5 * W])
    # 6 leans 45 deg forward: 5's TILT holds m g w sin(45 deg)
    assert joint(wp.joint_loads, 5, Dof.TILT).torque == pytest.approx(MG * W / math.sqrt(2), rel=1e-4)  # 0.7854


ANGLES = st.builds(JointAngles, pan=st.floats(-4, 4), tilt=st.floats(-UP, UP), left=st.floats(-4, 4),
                   right=st.floats(-4, 4))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trees(max_size=10), st.data())
def test_a_stable_working_pose_is_balanced_by_the_floor_alone(topology, data):
    """Whatever the angles: on the floor, none below it; if stable, the floor pushes (never pulls) with the
    whole weight, its moment balances the weight's, and every load is a finite non-negative number."""
    try:
        u = validate(topology)
    except InputError:
        assume(False)
    angles = {m: data.draw(ANGLES) for m in topology.modules if data.draw(st.booleans())}
    wp = working_pose(u, angles)
    assert below_floor(wp.posture) == [] and wp.lift >= 0 and wp.contacts
    n = len(topology.modules)
    assert wp.centre_of_mass == pytest.approx(wp.posture.centres.mean(axis=0))
    loads = [x for j in wp.joint_loads for x in (j.torque,)] + [
        x for c in wp.connection_loads for x in (c.pull, c.shear, c.bending, c.torsion)]
    assert all(np.isfinite(loads)) and min(loads, default=0) >= 0
    if wp.stable:
        assert all(f >= -1e-9 for f in wp.reactions.values())
        assert sum(wp.reactions.values()) == pytest.approx(n * MG)
    if n == 1:
        assert wp.joint_loads == () and wp.connection_loads == ()


def test_the_walker_stands_on_its_feet():
    """Hips tilted -90 deg: the feet below them carry everything, body and hips one width up.

    Each foot is under its hip's axle, so no TILT holds anything; the body hangs between its four hips, each
    EP-Face on it carrying a quarter of its weight (shear m g / 4) half a width out (bending m g w / 8)."""
    u = validate(load_topology(str(EXAMPLES / "walker-standing" / "topology.yaml"))[0])
    wp = working_pose(u)
    assert wp.contacts == (5, 6, 7, 8) and wp.stable and wp.collisions == () and wp.overloads() == []
    assert wp.lift == pytest.approx(W, abs=1e-6)
    # feet under the hips at (+-w, 0), (0, +-w): the hull's edge x + y = w + 2 h = 2 w is sqrt(2) w from the centre
    assert wp.margin == pytest.approx(math.sqrt(2) * W, rel=1e-5)
    assert all(r == pytest.approx(9 * MG / 4) for r in wp.reactions.values())
    for hip in (1, 2, 3, 4):
        assert joint(wp.joint_loads, hip, Dof.TILT).torque == pytest.approx(0, abs=1e-5)
        c = connection(wp.connection_loads, hip)
        assert c.shear == pytest.approx(MG / 4, rel=1e-4) and c.bending == pytest.approx(MG * W / 8, rel=1e-4)
        assert c.pull == pytest.approx(0, abs=1e-6)


def test_housings_square_a_turned_module_about_its_axle_and_keep_its_centre():
    # module 1 on 0's TOP, raised 0.3 rad: its box is turned 0.3 rad about its axle (y); its housing is squared
    top = Topology("pair", W, (0, 1), (Connection(1, Face.BOTTOM, 0, Face.TOP),), joints=((0, JointAngles(tilt=0.3)),))
    posture = forward_kinematics(validate(top))
    round_ = housings(posture)
    np.testing.assert_allclose(round_.centres, posture.centres, atol=1e-15)
    np.testing.assert_allclose(round_.frame(1)[:3, :3], np.eye(3), atol=1e-12)  # squared with gravity
    assert abs(posture.frame(1)[0, 2]) == pytest.approx(math.sin(0.3))  # the true box is turned
    # a quarter turn is the same cube: at multiples of 90 deg the housings are the boxes
    for tilt in (0.0, math.pi / 2, -math.pi / 2):
        top_q = Topology("pair", W, (0, 1), (Connection(1, Face.BOTTOM, 0, Face.TOP),),
                         joints=((0, JointAngles(tilt=tilt)),))
        p = forward_kinematics(validate(top_q))
        corners = np.sort(box_corners_of(housings(p)), axis=1)
        np.testing.assert_allclose(corners, np.sort(box_corners_of(p), axis=1), atol=1e-12)


def box_corners_of(posture) -> np.ndarray:
    return np.round(box_corners(posture.frames, posture.width), 12)


def test_round_housings_roll_on_their_wheels_instead_of_digging_into_the_floor():
    # the mobile manipulator half way up: with boxes module 4 drives a corner 16.6 mm into the floor and the whole
    # structure lifts onto it (unstable); its housing rolls, and the vehicle stays on the floor
    top, _ = load_topology(str(EXAMPLES / "mobile-manipulator-working" / "topology.yaml"))
    u = validate(top)
    half = {4: JointAngles(tilt=math.pi / 4), 5: JointAngles(tilt=math.pi / 8)}
    boxes = working_pose(u, half)
    assert boxes.lift == pytest.approx(W / 2 * (math.sqrt(2) - 1), abs=1e-9) and not boxes.stable
    rolled = working_pose(u, half, round_housings=True)
    assert rolled.lift == pytest.approx(0.0, abs=1e-12) and rolled.stable and rolled.contacts == (0, 1, 2, 3, 4)
