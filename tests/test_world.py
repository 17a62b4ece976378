"""The PyBullet world (smores_cli.execution.sim.world): drive, EP-Face connectors, helpers, motion capture.

Behaviour through the public API only (Fleet, plus true_poses/lifted/energised/apply_force).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from smores_cli.core.geometry import Face
from smores_cli.core.model import connection_key
from smores_cli.execution.sim import PyBulletWorld

W = 0.08


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def mated(world, a, face_a, b, face_b):
    """How far b is from mating its face_b exactly to a's face_a: (distance m, heading error rad)."""
    pa, pb = world.true_poses()[a], world.true_poses()[b]
    na = pa[2] + face_a.angle
    x, y = pa[0] + W * math.cos(na), pa[1] + W * math.sin(na)
    th = na + math.pi - face_b.angle
    return math.hypot(pb[0] - x, pb[1] - y), abs(wrap(pb[2] - th))


def facing(gap=0.0, offset=0.0, twist=0.0):
    """Module 0 at the origin heading +x; module 1 TOP-to-TOP in front of it, moved ``gap`` along the
    normal, ``offset`` across it and turned by ``twist``."""
    return {0: (0.0, 0.0, 0.0), 1: (W + gap, offset, math.pi + twist)}


# -- drive -------------------------------------------------------------------------------------------------
def test_straight_run_follows_v():
    th = 0.7
    with PyBulletWorld({0: (0.1, -0.2, th)}) as world:
        world.drive(0, 0.05, 0.0)
        world.step(4.0)
        world.stop()
        world.step(0.5)
        x, y, t = world.true_poses()[0]
    dx, dy = x - 0.1, y + 0.2
    along = dx * math.cos(th) + dy * math.sin(th)
    across = -dx * math.sin(th) + dy * math.cos(th)
    assert along == pytest.approx(0.20, abs=0.003)
    assert abs(across) < 0.001
    assert abs(wrap(t - th)) < math.radians(0.5)


def test_turn_follows_omega():
    with PyBulletWorld({0: (0.0, 0.0, 0.3)}) as world:
        world.drive(0, 0.0, 1.0)
        world.step(math.pi / 2)
        turned = wrap(world.true_poses()[0][2] - 0.3)
        assert math.degrees(turned) == pytest.approx(90.0, abs=3.0)  # lags the command by TAU_DRIVE
        world.stop()
        world.step(0.5)
        x, y, t = world.true_poses()[0]
    assert math.degrees(wrap(t - 0.3)) == pytest.approx(90.0, abs=1.0)
    assert math.hypot(x, y) < 0.001  # turning in place


def test_drive_is_clipped_to_the_limits():
    with PyBulletWorld({0: (0.0, 0.0, 0.0)}, max_speed=0.1, max_turn_rate=1.0) as world:
        world.drive(0, 5.0, 0.0)
        world.step(1.0)
        assert world.true_poses()[0][0] == pytest.approx(0.1, abs=0.005)
        world.drive(0, 0.0, -9.0)
        world.step(1.0)
        assert wrap(world.true_poses()[0][2]) == pytest.approx(-1.0, abs=0.05)


def test_a_driving_module_pushes_a_free_one():
    with PyBulletWorld({0: (0.0, 0.0, 0.0), 1: (0.12, 0.0, 0.0)}) as world:
        world.drive(0, 0.1, 0.0)
        world.step(2.0)
        poses = world.true_poses()
    assert poses[1][0] > 0.16  # pushed at least 4 cm
    assert poses[1][0] - poses[0][0] == pytest.approx(W, abs=0.003)  # in contact, not through each other
    assert abs(poses[1][1]) < 0.002


def test_wheels_do_not_slip_sideways_below_traction():
    # traction of a module: 0.7 * 0.44 kg * 9.81 m/s^2 = 3.0 N
    with PyBulletWorld({0: (0.0, 0.0, 0.0), 1: (1.0, 0.0, 0.0)}) as world:
        world.apply_force(0, 0.0, 2.0)  # sideways, below traction: held
        world.apply_force(1, 0.0, 4.0)  # above: slides
        world.step(1.0)
        poses = world.true_poses()
    assert abs(poses[0][1]) < 0.001
    assert poses[1][1] > 0.5


def test_modules_do_not_pass_through_each_other_head_on():
    with PyBulletWorld({0: (0.0, 0.0, 0.0), 1: (0.2, 0.0, math.pi)}) as world:
        world.drive(0, 0.1, 0.0)
        world.drive(1, 0.1, 0.0)
        world.step(2.0)
        poses = world.true_poses()
    assert poses[1][0] - poses[0][0] == pytest.approx(W, abs=0.003)


# -- EP-Face connectors --------------------------------------------------------------------------------------
def test_energised_face_in_acceptance_connects_and_snaps():
    with PyBulletWorld(facing(gap=0.003, offset=0.005, twist=math.radians(6))) as world:
        assert world.connections() == set()
        world.set_connector(1, Face.TOP, True)
        world.step(0.05)
        assert world.connections() == {connection_key(1, Face.TOP, 0, Face.TOP)}
        world.step(0.2)
        dist, twist = mated(world, 0, Face.TOP, 1, Face.TOP)
    assert dist < 0.0005 and twist < math.radians(0.2)


@pytest.mark.parametrize("face_a,face_b", [(Face.LEFT, Face.TOP), (Face.TOP, Face.RIGHT), (Face.BOTTOM, Face.LEFT)])
def test_connection_mates_any_pair_of_faces(face_a, face_b):
    na = face_a.angle
    th = na + math.pi - face_b.angle + 0.05
    poses = {"a": (0.0, 0.0, 0.0), "b": ((W + 0.002) * math.cos(na), (W + 0.002) * math.sin(na), th)}
    with PyBulletWorld(poses) as world:
        world.set_connector("a", face_a, True)
        world.step(0.3)
        assert world.connections() == {connection_key("a", face_a, "b", face_b)}
        dist, twist = mated(world, "a", face_a, "b", face_b)
    assert dist < 0.0005 and twist < math.radians(0.2)


@pytest.mark.parametrize("gap,offset,twist", [(0.0, 0.010, 0.0), (0.0, 0.0, math.radians(30)), (0.008, 0.0, 0.0)])
def test_outside_the_area_of_acceptance_nothing_connects(gap, offset, twist):
    with PyBulletWorld(facing(gap=gap, offset=offset, twist=twist)) as world:
        world.set_connector(0, Face.TOP, True)
        world.set_connector(1, Face.TOP, True)
        world.step(0.5)
        assert world.connections() == set()


def test_a_face_not_energised_does_not_connect():
    with PyBulletWorld(facing(gap=0.001)) as world:
        world.set_connector(0, Face.LEFT, True)  # the wrong face
        world.step(0.2)
        assert world.connections() == set()


def test_release_disconnects_when_neither_face_is_energised():
    key = connection_key(0, Face.TOP, 1, Face.TOP)
    with PyBulletWorld(facing(gap=0.002)) as world:
        world.set_connector(0, Face.TOP, True)
        world.set_connector(1, Face.TOP, True)
        world.step(0.1)
        assert world.connections() == {key}
        world.set_connector(0, Face.TOP, False)
        assert world.connections() == {key}  # 1's face still holds
        world.set_connector(1, Face.TOP, False)
        assert world.connections() == set()
        world.step(0.2)
        assert world.connections() == set()
        assert world.energised() == set()


def test_connection_holds_below_90_newtons_and_breaks_above():
    with PyBulletWorld(facing()) as world:
        world.set_connector(0, Face.TOP, True)
        world.step(0.1)
        world.apply_force(0, -80.0, 0.0)
        world.apply_force(1, 80.0, 0.0)
        world.step(0.5)
        assert len(world.connections()) == 1
        assert mated(world, 0, Face.TOP, 1, Face.TOP)[0] < 0.001
        world.apply_force(0, -100.0, 0.0)
        world.apply_force(1, 100.0, 0.0)
        world.step(0.5)
        assert world.connections() == set()


def test_connected_modules_are_a_structure_and_ignore_their_commands():
    with PyBulletWorld(facing(gap=0.001)) as world:
        world.set_connector(0, Face.TOP, True)
        world.step(0.1)
        before = world.true_poses()
        world.drive(0, -0.2, 0.0)  # driven apart
        world.drive(1, -0.2, 1.0)
        world.step(1.0)
        after = world.true_poses()
        assert len(world.connections()) == 1
        for e in (0, 1):
            assert math.dist(before[e][:2], after[e][:2]) < 0.001
        # undocked, a module drives again (its latest command)
        world.set_connector(0, Face.TOP, False)
        world.drive(1, 0.0, 0.0)
        world.step(1.0)
        assert world.true_poses()[0][0] < after[0][0] - 0.1


def test_a_free_module_pushes_a_structure_without_breaking_it():
    poses = {0: (0.0, 0.0, 0.0), 1: (W, 0.0, math.pi), 2: (-0.2, 0.0, 0.0)}
    with PyBulletWorld(poses, connections=[(0, Face.TOP, 1, Face.TOP)]) as world:
        world.drive(2, 0.1, 0.0)
        world.step(3.0)
        assert world.connections() == {connection_key(0, Face.TOP, 1, Face.TOP)}
        assert mated(world, 0, Face.TOP, 1, Face.TOP)[0] < 0.001
        assert world.true_poses()[0][0] > 0.02  # pushed


def test_initial_connections_exist_at_start():
    poses = {0: (0.0, 0.0, 0.0), 1: (W, 0.0, math.pi), 2: (0.0, W, -math.pi / 2)}
    conns = [(0, Face.TOP, 1, Face.TOP), (2, "TOP", 0, "LEFT")]
    with PyBulletWorld(poses, connections=conns) as world:
        expected = {connection_key(0, Face.TOP, 1, Face.TOP), connection_key(0, Face.LEFT, 2, Face.TOP)}
        assert world.connections() == expected
        assert world.energised() == set()
        world.step(0.5)
        assert world.connections() == expected
        world.set_connector(0, Face.LEFT, False)  # no face of it energised: it undocks
        assert world.connections() == {connection_key(0, Face.TOP, 1, Face.TOP)}


def test_inconsistent_initial_connection_is_refused():
    with pytest.raises(ValueError, match="do not"):
        PyBulletWorld({0: (0.0, 0.0, 0.0), 1: (0.2, 0.0, math.pi)}, connections=[(0, Face.TOP, 1, Face.TOP)])


# -- helpers ---------------------------------------------------------------------------------------------------
def _helper_below_module():
    """Module m heading +x with its RIGHT face at y = -W/2; helper h below it, TOP facing +y, 2 cm off."""
    return {"m": (0.0, 0.0, 0.0), "h": (0.0, -W - 0.02, math.pi / 2)}


def _pick_up(world):
    world.set_connector("h", Face.TOP, True)
    world.drive("h", 0.05, 0.0)
    world.step(0.6)
    world.drive("h", 0.0, 0.0)
    world.step(0.2)


def test_helper_lifts_carries_and_sets_down_a_module():
    with PyBulletWorld(_helper_below_module(), helpers=["h"]) as world:
        assert world.lifted() == set()
        _pick_up(world)
        assert world.connections() == {connection_key("h", Face.TOP, "m", Face.RIGHT)}
        assert world.lifted() == {"m"}
        # the lifted module's own commands do nothing
        before = world.true_poses()["m"]
        world.drive("m", 0.2, 2.0)
        world.step(1.0)
        assert math.dist(before[:2], world.true_poses()["m"][:2]) < 0.001
        world.drive("m", 0.0, 0.0)
        # the helper carries it: forward, then a quarter turn
        world.drive("h", 0.1, 0.0)
        world.step(1.0)
        world.drive("h", 0.0, 1.0)
        world.step(math.pi / 2)
        world.drive("h", 0.0, 0.0)
        world.step(0.3)
        h = world.true_poses()["h"]
        assert h[1] > 0.0  # moved about 10 cm
        dist, twist = mated(world, "h", Face.TOP, "m", Face.RIGHT)
        assert dist < 0.001 and twist < math.radians(0.5)
        # set down: drives on its own again
        world.set_connector("h", Face.TOP, False)
        assert world.lifted() == set() and world.connections() == set()
        before = world.true_poses()["m"]
        world.drive("m", 0.05, 0.0)
        world.step(1.0)
        assert math.dist(before[:2], world.true_poses()["m"][:2]) == pytest.approx(0.05, abs=0.003)


def test_helper_pushes_a_lifted_module_home_then_lets_go():
    # module s with its BOTTOM at x = 0.12, 8 cm from m's LEFT face, which is to dock to it
    poses = {"s": (0.16, 0.0, 0.0), "m": (0.0, 0.0, -math.pi / 2), "h": (-W - 0.02, 0.0, 0.0)}
    with PyBulletWorld(poses, helpers=["h"]) as world:
        world.set_connector("h", Face.TOP, True)
        world.drive("h", 0.05, 0.0)
        world.step(0.6)
        assert world.lifted() == {"m"}
        world.set_connector("m", Face.LEFT, True)
        world.step(1.6)  # about 7 cm to go at 5 cm/s
        assert connection_key("m", Face.LEFT, "s", Face.BOTTOM) in world.connections()
        assert world.lifted() == set()  # joined the structure: set down
        # the helper holding a structure is held by it: its commands are ignored until it lets go
        before = world.true_poses()["h"]
        world.drive("h", -0.1, 0.0)
        world.step(0.5)
        assert math.dist(before[:2], world.true_poses()["h"][:2]) < 0.001
        world.set_connector("h", Face.TOP, False)
        world.step(0.5)
        assert world.connections() == {connection_key("m", Face.LEFT, "s", Face.BOTTOM)}
        assert world.true_poses()["h"][0] < before[0] - 0.03


# -- motion capture, time, determinism ----------------------------------------------------------------------------
def _grid(n=16, spacing=0.3):
    side = math.ceil(math.sqrt(n))
    return {i: ((i % side) * spacing, (i // side) * spacing, 0.1 * i) for i in range(n)}


def test_noise_free_mocap_equals_true_poses():
    with PyBulletWorld(_grid(4)) as world:
        world.drive(1, 0.1, 0.5)
        world.step(0.5)
        truth = world.true_poses()
        sample = world.mocap()
    assert set(sample) == set(truth)
    for e, s in sample.items():
        assert (s.module, s.x, s.y, s.theta) == (e, *truth[e])
        assert s.t == pytest.approx(0.5)


def test_mocap_noise_has_the_given_spread():
    poses = _grid(25)
    with PyBulletWorld(poses, pose_noise=0.01, heading_noise=0.02, seed=3) as world:
        dx, dth = [], []
        for _ in range(20):
            world.step(0.01)
            truth = world.true_poses()
            for e, s in world.mocap().items():
                dx += [s.x - truth[e][0], s.y - truth[e][1]]
                dth.append(wrap(s.theta - truth[e][2]))
    assert np.std(dx) == pytest.approx(0.01, rel=0.15)
    assert abs(np.mean(dx)) < 0.002
    assert np.std(dth) == pytest.approx(0.02, rel=0.15)


def test_mocap_is_sampled_at_mocap_hz():
    with PyBulletWorld({0: (0.0, 0.0, 0.0)}, mocap_hz=50, physics_hz=240) as world:
        assert world.mocap()[0].t == 0.0
        seen = set()
        for _ in range(240):
            world.step(1 / 240)
            seen.add(world.mocap()[0].t)
            assert 0 <= world.time() - world.mocap()[0].t < 1 / 50
        assert world.time() == pytest.approx(1.0)
    assert len(seen) == 51  # t = 0 and 50 more in one second


def test_step_rounds_to_physics_steps_and_carries_the_remainder():
    with PyBulletWorld({0: (0.0, 0.0, 0.0)}, physics_hz=240) as world:
        world.step(1 / 40)
        assert world.time() == pytest.approx(6 / 240)
        for _ in range(100):
            world.step(0.001)
        assert world.time() == pytest.approx(0.125, abs=0.5 / 240)
        with pytest.raises(ValueError):
            world.step(-1.0)


def _run(seed, noise=0.01):
    poses = _grid(9, spacing=0.15)
    with PyBulletWorld(poses, helpers=[8], pose_noise=noise, heading_noise=noise, seed=seed) as world:
        for k in range(40):
            for e in world.ids():
                world.drive(e, 0.15 * math.sin(k / 7 + e), 1.5 * math.cos(k / 5 + 2 * e))
            if k == 10:
                world.set_connector(4, Face.TOP, True)
            world.step(1 / 40)
        return world.true_poses(), {e: (s.x, s.y, s.theta) for e, s in world.mocap().items()}, world.connections()


def test_same_seed_and_commands_give_identical_runs():
    a, b = _run(5), _run(5)
    assert a == b


def test_different_seeds_give_different_noise_not_different_physics():
    (truth_a, mocap_a, _), (truth_b, mocap_b, _) = _run(1), _run(2)
    assert truth_a == truth_b
    assert mocap_a != mocap_b


# -- the interface -----------------------------------------------------------------------------------------------
def test_ids_and_unknown_ids():
    with PyBulletWorld({"b": (0, 0, 0), 2: (1, 0, 0), 1: (2, 0, 0)}) as world:
        assert world.ids() == [1, 2, "b"]
        with pytest.raises(KeyError):
            world.drive("nope", 0.1, 0.0)
        with pytest.raises(KeyError):
            world.set_connector(7, Face.TOP, True)
    with pytest.raises(ValueError):
        PyBulletWorld({0: (0, 0, 0)}, helpers=[1])


def test_gui_without_display_runs_headless_and_says_so(monkeypatch, capfd):
    monkeypatch.delenv("DISPLAY", raising=False)
    with PyBulletWorld({0: (0.0, 0.0, 0.0)}, gui=True) as world:
        world.drive(0, 0.1, 0.0)
        world.step(0.1)
    out, err = capfd.readouterr()
    assert out == ""
    assert "headless" in err


def test_close_is_idempotent():
    world = PyBulletWorld({0: (0.0, 0.0, 0.0)})
    world.close()
    world.close()
