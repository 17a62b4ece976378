import math

import numpy as np
import pytest

from smores_cli.core.errors import InputError
from smores_cli.core.geometry import Face
from smores_cli.core.model import Connection, Floor, Poses, Topology
from smores_cli.core.validation import check_floor, check_structure, validate

from .conftest import load_task

T, B, L, R = Face.TOP, Face.BOTTOM, Face.LEFT, Face.RIGHT


def topo(modules, *conns, w=0.08):
    return Topology("t", w, tuple(modules), tuple(Connection(*c) for c in conns))


@pytest.mark.parametrize("t,field,words", [
    (topo([]), "modules", "no modules"),
    (topo([0], w=0.0), "module_width", "not a positive finite number"),
    (topo([0], w=-0.08), "module_width", "not a positive finite number"),
    (topo([0], w=float("inf")), "module_width", "not a positive finite number"),
    (topo([0, 1, 0], (0, T, 1, B)), "modules[2]", "listed twice"),
    (topo([0, 1], (0, T, 7, B)), "connections[0].b", "unknown module 7"),
    (topo([0, 1], (0, T, 0, B)), "connections[0]", "connected to itself"),
    (topo([0, 1, 2], (0, T, 1, B), (2, B, 0, T)), "connections[1].face_b", "face TOP of module 0 is used twice"),
    (topo([0, 1], (0, B, 1, B, 1)), "connections[0].orientation", "orientation 1"),
    (topo([0, 1, 2], (0, T, 1, B), (1, T, 2, B), (2, T, 0, B)), "connections[2]", "closes a loop"),
    (topo([0, 1, 2], (0, T, 1, B)), "modules[2]", "disconnected"),
])
def test_structure_errors_name_the_field(t, field, words):
    with pytest.raises(InputError) as info:
        check_structure(t)
    assert info.value.field == field
    assert words in info.value.message
    assert info.value.subject == "topology"


def test_bottom_bottom_orientation_0_is_fine():
    assert validate(topo([0, 1], (0, B, 1, B, 0))).root in (0, 1)


def test_spanning_tree_drops_loop_closing_connections_in_file_order():
    # a 2x2 square of modules closes a loop; the last connection listed is dropped
    t = topo([0, 1, 2, 3], (1, B, 0, T), (2, R, 1, L), (3, T, 2, B), (0, L, 3, R))
    with pytest.raises(InputError):
        check_structure(t)
    kept = check_structure(t, spanning_tree=True)
    assert kept.dropped == (t.connections[3],)
    assert len(kept.connections) == 3
    assert validate(t, spanning_tree=True).topology.dropped == (t.connections[3],)


def test_single_module_is_valid():
    u = validate(topo(["solo"]))
    assert u.root == "solo" and u.tree.height == 0


def _floor(rows, helpers=()):
    return Floor(Poses(tuple(range(len(rows))), np.array(rows, dtype=float)),
                 Poses(tuple(h for h, _ in helpers), np.array([p for _, p in helpers], dtype=float).reshape(-1, 3)))


def test_floor_count_mismatch():
    t, _ = load_task("mobile-manipulator")
    with pytest.raises(InputError, match="6 module poses given for a topology of 7"):
        check_floor(_floor([[i, 0, 0] for i in range(6)]), t)


def test_floor_non_finite_is_named():
    t = topo([0, 1], (0, T, 1, B))
    with pytest.raises(InputError) as info:
        check_floor(_floor([[0, 0, 0], [1, np.nan, 0]]), t)
    assert info.value.field == "modules.1.y"


def test_floor_too_close_names_both_including_helpers():
    t = topo([0, 1], (0, T, 1, B))
    with pytest.raises(InputError) as info:
        check_floor(_floor([[0, 0, 0], [0.5, 0, 0]], helpers=[("H", [0.05, 0.0, 0.0])]), t)
    assert "0" in info.value.message and "'H'" in info.value.message and info.value.subject == "poses"
    # exactly w apart is allowed ("closer than w" is the error)
    check_floor(_floor([[0, 0, 0], [0.08, 0, 0]]), t)


def test_helper_id_clashing_with_module_id():
    t = topo([0, 1], (0, T, 1, B))
    with pytest.raises(InputError, match="helper id 1 clashes with module id 1"):
        check_floor(_floor([[0, 0, 0], [1, 0, 0]], helpers=[(1, [2.0, 0, 0])]), t)


def test_ids_equal_as_text_are_one_module():
    # 1 and "1" would both be "1" as JSON keys: reject instead of losing a target
    t = topo([0, 1], (0, T, 1, B))
    floor = Floor(Poses((1, "1"), np.array([[0.0, 0, 0], [1.0, 0, 0]])), Poses((), np.zeros((0, 3))))
    with pytest.raises(InputError, match="module id '1' clashes with module id 1"):
        check_floor(floor, t)


def _poses(rows, helpers=()):
    return Floor(modules=Poses(tuple(range(len(rows))), np.array(rows, dtype=float)),
                 helpers=Poses(tuple(h for h, _ in helpers), np.array([p for _, p in helpers], dtype=float).reshape(-1, 3)))


def test_cubes_w_apart_at_other_headings_overlap():
    """Centres 9 cm apart pass check_floor (> w), but a cube turned by 45 degrees reaches 0.09 - 0.04 sqrt(2) =
    3.34 cm from the other's centre, 6.6 mm inside its face."""
    from smores_cli.core.validation import overlapping

    (a, b, depth), = overlapping(_poses([[0, 0, 0], [0.09, 0, math.pi / 4]]), 0.08)
    assert (a, b) == (0, 1) and depth == pytest.approx(0.04 + 0.04 * math.sqrt(2) - 0.09)
    assert overlapping(_poses([[0, 0, 0], [0.10, 0, math.pi / 4]]), 0.08) == []  # 0.0434 m: clear
    assert overlapping(_poses([[0, 0, 0], [0.08, 0, 0]]), 0.08) == []  # touching side by side
    assert overlapping(_poses([[0, 0, 0], [0.08, 0, 0.02]]), 0.08) == []  # 0.8 mm: within motion-capture noise
    (a, b, _), = overlapping(_poses([[0, 0, 0]], helpers=[("H", [0.0, 0.09, 0.7])]), 0.08)
    assert (a, b) == (0, "H")


def test_overlapping_start_squares_are_refused_naming_both_modules_and_the_line(tmp_path):
    """Centres 9 cm apart at headings 45 degrees apart: the squares intersect by 6.6 mm (more than mocap noise)."""
    from .test_cli import run

    (tmp_path / "t.yaml").write_text("modules: [0, 1]\nconnections:\n  - {a: 1, face_a: BOTTOM, b: 0, face_b: TOP}\n")
    (tmp_path / "p.yaml").write_text("modules:\n  0: {x: 0.0, y: 0.0, theta: 0.0}\n"
                                     "  1: {x: 0.09, y: 0.0, theta: 0.7854}\n")
    for command in (["plan", "t.yaml", "p.yaml", "-o", "plan.json"], ["validate", "t.yaml", "--poses", "p.yaml"]):
        r = run(command, tmp_path)
        assert r.rc == 1 and not (tmp_path / "plan.json").exists()
        assert r.err.startswith("smores: error: p.yaml:3: modules.1: 0 and 1 overlap by 6.6 mm at their start poses")
        assert len(r.err.splitlines()) == 1 and "Traceback" not in r.err


def test_squares_that_touch_or_overlap_within_the_noise_are_accepted():
    w = 0.08
    t = Topology("pair", w, (0, 1), (Connection(1, Face.BOTTOM, 0, Face.TOP),))
    check_floor(_poses([[0, 0, 0], [0.08, 0, 0]]), t)  # side by side
    check_floor(_poses([[0, 0, 0], [0.08, 0, 0.02]]), t)  # 0.8 mm
    with pytest.raises(InputError, match="overlap by"):
        check_floor(_poses([[0, 0, 0], [0.09, 0, math.pi / 4]]), t)