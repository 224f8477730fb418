"""Collision model (coal through pinocchio), conservative path checking, and the scene file."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from calib.errors import InputError
from calib.files import atomic_write_text, dump_yaml
from grasp.kinematics import UR5, UR5E
from grasp.kinematics.dh import chain_frames
from grasp.motion.cell import cell_checker
from grasp.motion.collision import ADVANCE_SLACK_M, LinearPath, _lever_arms
from grasp.motion.robot_geometry import arm_parts
from grasp.motion.scene import Scene, default_scene, load_scene
from grasp.motion.shapes import Shape


@pytest.fixture(scope="module")
def scene():
    return default_scene()


@pytest.fixture(scope="module")
def checker(scene):
    return cell_checker(scene)


def random_free_configs(checker, count, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = rng.uniform([-np.pi, -np.pi, -np.pi, -np.pi, -np.pi, -np.pi], [np.pi, 0.0, np.pi, np.pi, np.pi, np.pi])
        if checker.is_free(q):
            out.append(q)
    return np.array(out)


def test_default_scene_has_a_table_a_rack_and_ten_tubes(scene):
    names = [shape.name for shape in scene.environment()]
    assert names[:2] == ["table", "rack"] and len(scene.tubes) == 10
    rack_top = scene.rack.T_frame_shape[2, 3] + scene.rack.dims[2] / 2
    for tube in scene.tubes:
        assert tube.bottom_z < rack_top < tube.top_z
        assert abs(tube.x - 0.45) <= 0.1 and abs(tube.y) <= 0.05
    assert "tube_3" not in [s.name for s in scene.environment(without_tube="tube_3")]


def test_is_free_means_every_pair_at_least_the_clearance_apart(checker):
    rng = np.random.default_rng(1)
    free_count = 0
    for q in rng.uniform(-np.pi, np.pi, (300, 6)):
        distances = checker.pair_distances(q)
        assert checker.is_free(q) == (distances.min() >= checker.clearance_m)
        assert checker.group_distances(q).min() == pytest.approx(distances.min(), abs=1e-12)
        free_count += checker.is_free(q)
    assert 10 < free_count < 290


def test_clearance_is_configurable(scene, checker):
    q = random_free_configs(checker, 1, 2)[0]
    distance = checker.pair_distances(q).min()
    assert cell_checker(scene, clearance_m=distance - 1e-4).is_free(q)
    assert not cell_checker(scene, clearance_m=distance + 1e-4).is_free(q)


def test_self_collision_is_detected():
    arm_only = cell_checker(Scene())  # no table, rack or tubes: only robot-robot pairs
    assert arm_only.is_free([2.4, -1.4, 1.9, -2.1, -1.57, 0.0])
    folded = np.array([2.4, -1.4, 3.1, -2.1, -1.57, 0.0])  # elbow folded fully back onto the upper arm
    distance, a, b = arm_only.closest_pair(folded)
    assert not arm_only.is_free(folded) and distance < 0.01
    assert {a, b} <= {"base", "shoulder", "upper_arm", "elbow", "forearm", "wrist_1", "wrist_2", "wrist_3",
                      "gripper_body", "finger_left", "finger_right"}


def _shape_points(shape):
    if shape.kind == "box":
        local = np.array(list(itertools.product(*[(-d / 2, d / 2) for d in shape.dims])))
    else:
        radius, length = shape.dims
        ends = [(0, 0, -length / 2), (0, 0, length / 2)]
        offsets = radius * np.vstack([np.eye(3), -np.eye(3)])
        local = np.array([np.add(e, o) for e in ends for o in offsets])
    return local @ shape.T_frame_shape[:3, :3].T + shape.T_frame_shape[:3, 3]


@pytest.mark.parametrize("dh", [UR5, UR5E], ids=["ur5", "ur5e"])
def test_lever_arms_bound_how_far_any_part_point_moves(dh, scene):
    rng = np.random.default_rng(3)
    parts = arm_parts(dh) + scene.gripper.parts()
    for q in rng.uniform(-np.pi, np.pi, (50, 6)):
        dq = rng.normal(0, 1e-4, 6)
        before, after = chain_frames(dh, q), chain_frames(dh, q + dq)
        for part in parts:
            points = _shape_points(part.shape)
            moved = [F[part.link][:3, :3] @ points.T + F[part.link][:3, 3:] for F in (before, after)]
            displacement = np.linalg.norm(moved[1] - moved[0], axis=0).max()
            assert displacement <= _lever_arms(dh, part) @ np.abs(dq) * (1 + 1e-3) + 1e-12


def test_conservative_advancement_is_sound_against_dense_sampling(checker):
    configs = random_free_configs(checker, 40, 4)
    verdicts = []
    for q_a, q_b in zip(configs[::2], configs[1::2]):
        q_b = q_a + 0.5 * (q_b - q_a)
        path = LinearPath(q_a, q_b)
        check = checker.check_path(path)
        dense = np.array([checker.pair_distances(path.position(u)).min() for u in np.linspace(0, 1, 300)])
        if check.free:
            assert dense.min() >= checker.clearance_m - 1e-9
            assert check.min_distance_m >= dense.min() - 1e-9
        else:
            at_failure = checker.group_distances(path.position(check.failed_at)).min()
            assert at_failure < checker.clearance_m + ADVANCE_SLACK_M
        if dense.min() < checker.clearance_m:
            assert not check.free
        verdicts.append(check.free)
    assert 2 <= sum(verdicts) <= 18


def _write_scene(tmp_path, mapping, name="scene.yaml"):
    path = tmp_path / name
    atomic_write_text(path, dump_yaml(mapping))
    return path


def test_scene_yaml_round_trip(tmp_path, scene):
    rack_center = scene.rack.T_frame_shape[:3, 3].tolist()
    path = _write_scene(tmp_path, {
        "robot": "ur5e", "clearance_m": 0.02,
        "table": {"center_m": [0.3, 0.0, -0.025], "size_m": [1.4, 1.6, 0.05]},
        "rack": {"center_m": rack_center, "size_m": list(scene.rack.dims)},
        "tubes": {"radius_m": 0.008, "length_m": 0.1, "inserted_m": 0.05,
                  "positions_m": [[t.x, t.y] for t in scene.tubes]},
        "obstacles": [{"name": "post", "kind": "box", "center_m": [0.0, 0.5, 0.3], "size_m": [0.1, 0.1, 0.6]},
                      {"name": "bottle", "kind": "cylinder", "center_m": [0.3, 0.4, 0.1], "radius_m": 0.03,
                       "length_m": 0.2, "rotvec_rad": [0.0, 0.0, 0.0]},
                      {"kind": "sphere", "center_m": [0.2, -0.5, 0.3], "radius_m": 0.05}]})
    loaded = load_scene(path)
    assert loaded.robot == "ur5e" and loaded.clearance_m == 0.02
    assert [t.name for t in loaded.tubes] == [t.name for t in scene.tubes]
    assert np.allclose([[t.x, t.y, t.bottom_z, t.top_z] for t in loaded.tubes],
                       [[t.x, t.y, t.bottom_z, t.top_z] for t in scene.tubes])
    assert [o.name for o in loaded.obstacles] == ["post", "bottle", "obstacle_2"]
    assert cell_checker(loaded).pair_count > cell_checker(scene).pair_count


@pytest.mark.parametrize("mapping, fragment", [
    ({"robot": "ur10"}, "robot must be one of"),
    ({"clearence_m": 0.01}, "unknown scene key 'clearence_m'"),
    ({"clearance_m": -0.01}, "clearance_m must be in 0..0.5 m"),
    ({"rack": {"center_m": [450, 0, 30], "size_m": [0.2, 0.1, 0.06]}}, "looks like millimetres"),
    ({"table": {"center_m": [0, 0], "size_m": [1, 1, 1]}}, "table.center_m must be a list of 3 numbers"),
    ({"rack": {"center_m": [0, 0, 0]}}, "rack needs size_m"),
    ({"tubes": {"positions_m": [[0.4, 0.0]]}}, "tubes need a rack"),
    ({"obstacles": [{"name": "x", "kind": "cone", "center_m": [0, 0, 0], "radius_m": 0.1}]}, "x.kind must be"),
    ({"obstacles": {"name": "x"}}, "obstacles must be a list"),
])
def test_bad_scene_files_name_the_file_and_the_cause(tmp_path, mapping, fragment):
    path = _write_scene(tmp_path, mapping)
    with pytest.raises(InputError) as error:
        load_scene(path)
    assert fragment in str(error.value) and str(path) in str(error.value)


def test_malformed_and_missing_scene_files(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("table: [unclosed\n")
    with pytest.raises(InputError, match="malformed scene file"):
        load_scene(broken)
    with pytest.raises(InputError, match="scene file not found"):
        load_scene(tmp_path / "absent.yaml")


def test_sampled_segments_agree_with_dense_checks_and_cache_and_clearance_copies(scene, checker):
    rng = np.random.default_rng(11)
    free = random_free_configs(checker, 40, 12)
    agreed = blocked = 0
    for q_a, q_b in zip(free[:-1], free[1:]):
        dense = all(checker.is_free(q_a + u * (q_b - q_a)) for u in np.linspace(0.0, 1.0, 400))
        sampled = checker.segment_seems_free(q_a, q_b)
        # The samples are a subset of what a dense check sees in blocked segments only when they hit; a sampled
        # "free" may never contradict a proof of "blocked" somewhere a dense check also finds it.
        agreed += sampled == dense
        blocked += not dense
        if checker.segment_is_free(q_a, q_b):
            assert sampled
    assert blocked > 5 and agreed >= len(free) - 3
    assert cell_checker(scene) is checker  # same content: the cached checker
    roomy, rebuilt = checker.with_clearance(0.03), cell_checker(scene, clearance_m=0.03)
    Q = rng.uniform(-np.pi, np.pi, (400, 6))
    assert [roomy.is_free(q) for q in Q] == [rebuilt.is_free(q) for q in Q]
    assert sum(roomy.is_free(q) for q in Q) < sum(checker.is_free(q) for q in Q)


def _surface_points(shape: Shape, count: int = 720) -> np.ndarray:
    """Points on the shape's outermost features in its parent frame: box corners, cylinder rims, capsule and sphere
    surfaces (metres)."""
    angle = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    if shape.kind == "box":
        local = np.array(list(itertools.product(*[(-d / 2, d / 2) for d in shape.dims])))
    elif shape.kind == "cylinder":
        radius, length = shape.dims
        ring = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), np.zeros(count)])
        local = np.vstack([ring + [0, 0, -length / 2], ring + [0, 0, length / 2]])
    else:
        radius, length = (shape.dims[0], 0.0) if shape.kind == "sphere" else shape.dims
        directions = np.random.default_rng(0).normal(size=(20000, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        local = np.vstack([directions * radius + [0, 0, -length / 2], directions * radius + [0, 0, length / 2]])
    return local @ shape.T_frame_shape[:3, :3].T + shape.T_frame_shape[:3, 3]


@pytest.mark.parametrize("kind, dims", [("box", (0.06, 0.09, 0.11)), ("cylinder", (0.008, 0.12)),
                                        ("capsule", (0.04, 0.3)), ("sphere", (0.05,))])
def test_box_bounds_hold_the_shape_tightly(kind, dims):
    rng = np.random.default_rng(3)
    for _ in range(5):
        R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R * np.sign(np.linalg.det(R)), rng.normal(size=3)
        shape = Shape("s", kind, dims, T)
        low, high = shape.box_bounds
        points = _surface_points(shape)
        assert np.all(points >= low - 1e-12) and np.all(points <= high + 1e-12)
        assert np.allclose(points.min(axis=0), low, atol=2e-4) and np.allclose(points.max(axis=0), high, atol=2e-4)
