import math

import numpy as np
import pytest
from hypothesis import given

from smores_cli.core.errors import InputError
from smores_cli.core.geometry import Face, compose
from smores_cli.core.model import Connection, Topology
from smores_cli.core.root_search import find_root
from smores_cli.core.unfolding import unfold
from smores_cli.core.validation import check_structure

from .conftest import load_task
from .strategies import trees

W = 0.08


def _float_unfold(t: Topology):
    """Independent Eq. 2 in floating point: BFS from the root composing p_ji = [w cos a(c), w sin a(c), a(c)+pi-a(c')]."""
    root = find_root(t)[0]
    pose = {root: np.zeros(3)}
    frontier = [root]
    while frontier:
        nxt = []
        for v in frontier:
            for c in t.connections:
                if v in (c.a, c.b) and c.other(v) not in pose:
                    u, fc, fu = c.other(v), c.face_of(v), c.face_of(c.other(v))
                    local = np.array([[t.module_width * math.cos(fc.angle), t.module_width * math.sin(fc.angle),
                                       fc.angle + math.pi - fu.angle]])
                    pose[u] = compose(pose[v], local)[0]
                    nxt.append(u)
        frontier = nxt
    return pose


def test_mobile_manipulator_unfolds_as_fig8g():
    topology, _ = load_task("mobile-manipulator")
    u = unfold(topology)
    poses = u.poses()
    expect = {0: (0, 0, 0), 3: (0, W, math.pi / 2), 1: (0, -W, -math.pi / 2), 2: (W, 0, 0),
              4: (-W, 0, 0), 5: (-2 * W, 0, 0), 6: (-3 * W, 0, 0)}
    for v, (x, y, th) in expect.items():
        px, py, pt = poses.pose(v)
        assert (px, py) == pytest.approx((x, y), abs=1e-12)
        assert math.cos(pt - th) == pytest.approx(1.0)
    assert u.tree.height == 3


def test_rc_car_unfolds_into_a_block_of_seven():
    topology, _ = load_task("rc-car")
    cells = unfold(topology).cells
    assert sorted(c[:2] for c in cells.values()) == sorted([(0, 0), (0, 1), (0, -1), (-1, -1), (-1, 1), (1, -1), (1, 1)])
    # targets 1 and 2 dock side faces to the root's sides, facing the same way as the root
    assert cells[1] == (0, 1, 0) and cells[2] == (0, -1, 0)


@given(trees(max_size=14))
def test_lattice_unfolding_matches_float_eq2_and_definition1(t):
    t = check_structure(t)
    ref = _float_unfold(t)
    spots = [tuple(np.round(p[:2] / t.module_width).astype(int)) for p in ref.values()]
    planar = len(set(spots)) == len(spots)
    if not planar:
        with pytest.raises(InputError, match="unfold onto the spot"):
            unfold(t)
        return
    poses = unfold(t).poses()
    for v, p in ref.items():
        q = poses.pose(v)
        assert q[:2] == pytest.approx(p[:2], abs=1e-9)
        assert math.cos(q[2] - p[2]) == pytest.approx(1.0)
    for c in t.connections:  # Definition 1.2: adjacent modules are w apart, their faces mate
        pa, pb = poses.pose(c.a), poses.pose(c.b)
        assert np.linalg.norm(pa[:2] - pb[:2]) == pytest.approx(t.module_width)
        na = pa[2] + c.face_a.angle
        assert (pb[:2] - pa[:2]) / t.module_width == pytest.approx((math.cos(na), math.sin(na)), abs=1e-9)
        nb = pb[2] + c.face_b.angle
        assert math.cos(na - nb) == pytest.approx(-1.0)


def test_collision_names_both_modules():
    # a spiral 0 -> 1 -> 2 -> 3 -> 4 that turns left every step comes back onto module 0's neighbourhood
    conns = (Connection(1, Face.BOTTOM, 0, Face.TOP), Connection(2, Face.RIGHT, 1, Face.LEFT),
             Connection(3, Face.TOP, 2, Face.BOTTOM), Connection(4, Face.LEFT, 3, Face.RIGHT),
             Connection(5, Face.BOTTOM, 0, Face.LEFT))
    t = Topology("spiral", W, (0, 1, 2, 3, 4, 5), conns)
    ref = _float_unfold(t)
    clashes = {frozenset((a, b)) for a in ref for b in ref if a != b and np.allclose(ref[a][:2], ref[b][:2])}
    assert clashes, "the fixture must contain a collision"
    with pytest.raises(InputError) as info:
        unfold(check_structure(t))
    named = {v for v in t.modules if f" {v} " in f" {info.value.message.replace(',', ' ')} "}
    assert any(pair <= named for pair in clashes)
