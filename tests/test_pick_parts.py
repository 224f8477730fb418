"""The executor's parts that need no cell: the base mapping's uncertainty, the layout file, the trials' failure
classes and interval, and the split of a plan into servoJ runs and gripper actions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml

from calib.errors import InputError
from calib.transforms import make_transform
from grasp.depth.camera import Intrinsics
from grasp.pick.execute import arm_runs
from grasp.pick.layout import parse_slot, read_layout
from grasp.pick.mapping import calibration_covariance, tops_in_base
from grasp.pick.planning import UNSEEN_TUBES_HEIGHT_M, pick_scene
from grasp.pick.perception import Perception
from grasp.pick.record import append_record
from grasp.pick.trials import classify, outcome_changes, paired_test, pending_picks, run_trials, wilson_interval
from grasp.pick.view_merge import merge_views
from grasp.tubes.tops import TubeTop

INTRINSICS = Intrinsics(615.0, 615.0, 320.0, 240.0, 640, 480)


def top_at(x, y, z, points=80):
    return TubeTop(np.array([x, y, z]), 0.008, 0.05, np.array([0.0, 0.0, -1.0]), 0.8, points)


def test_tops_map_through_the_chain_and_rotation_error_grows_with_distance():
    T_base_ee = make_transform(np.diag([1.0, -1.0, -1.0]), [0.1, -0.4, 0.5])
    T_ee_cam = make_transform(np.eye(3), [0.03, -0.06, 0.045])
    tubes = tops_in_base([top_at(0.0, 0.0, 0.3), top_at(0.1, 0.0, 0.3)], T_base_ee, T_ee_cam, INTRINSICS,
                         np.zeros(3), np.full(3, np.radians(0.1)))
    expected = T_base_ee @ T_ee_cam @ np.array([0.0, 0.0, 0.3, 1.0])
    assert np.allclose(tubes[0].top_base_m, expected[:3])
    assert tubes[1].sigma_xy_m > tubes[0].sigma_xy_m > 0.3 * np.radians(0.1) * 0.9
    # A point on the flange origin does not move with the mount's rotation error.
    assert np.allclose(calibration_covariance(np.zeros(3), np.eye(3), np.zeros(3), np.full(3, 0.01)), 0.0)


def test_a_silhouette_top_is_uncertain_along_its_axis_and_stands_taller_in_the_collision_scene(tmp_path):
    T_base_cam = make_transform(np.diag([1.0, -1.0, -1.0]), [0.1, -0.4, 0.5])
    seen = replace(top_at(0.0, 0.0, 0.3), height_sigma_m=0.008)
    unended = replace(top_at(0.02, 0.0, 0.3), height_sigma_m=0.05)  # a silhouette whose top end was not seen
    depth, silhouette, guess = tops_in_base([top_at(0.0, 0.0, 0.3), seen, unended], T_base_cam, np.eye(4),
                                            INTRINSICS, np.zeros(3), np.zeros(3))
    assert silhouette.sigma_base_m[2] == pytest.approx(0.008, rel=1e-3) and depth.sigma_base_m[2] < 0.001
    assert silhouette.sigma_xy_m == pytest.approx(0.3 / INTRINSICS.fx, rel=1e-3)
    rack = {"T_base_rack": make_transform(np.eye(3), [0.0, 0.0, 0.1]).tolist(), "size_m": [0.2, 0.1, 0.05],
            "depth_m": 0.04, "rows": 2, "cols": 5, "pitch_m": 0.024}
    path = tmp_path / "layout.yaml"
    path.write_text(yaml.safe_dump({"racks": {"source": rack, "destination": {**rack, "T_base_rack": make_transform(
        np.eye(3), [0.5, 0.0, 0.1]).tolist()}}}))
    tubes = {t.name: t for t in pick_scene(read_layout(path), [depth, silhouette, guess]).tubes}
    assert tubes[depth.name].top_z == pytest.approx(depth.top_base_m[2])
    assert tubes[silhouette.name].top_z == pytest.approx(silhouette.top_base_m[2] + 2 * 0.008)
    # 2 sigmas would reach 0.3 m; the rack's tubes are assumed to stay UNSEEN_TUBES_HEIGHT_M above its top face.
    assert tubes[guess.name].top_z == pytest.approx(0.1 + UNSEEN_TUBES_HEIGHT_M)


def test_layout_file_and_slots(tmp_path):
    rack = {"T_base_rack": np.eye(4).tolist(), "size_m": [0.2, 0.1, 0.05], "depth_m": 0.04, "rows": 2, "cols": 5,
            "pitch_m": 0.024}
    path = tmp_path / "layout.yaml"
    path.write_text(yaml.safe_dump({"racks": {"source": rack, "destination": rack}}))
    layout = read_layout(path)
    assert np.allclose(layout.destination.slot_top(0, 0), [-2 * 0.024, -0.012, 0.0])
    with pytest.raises(InputError, match="outside the 2 x 5"):
        layout.destination.slot_top(2, 0)
    path.write_text(yaml.safe_dump({"racks": {"source": rack}}))
    with pytest.raises(InputError, match="source and destination"):
        read_layout(path)
    assert parse_slot("1,3") == (1, 3)
    with pytest.raises(InputError, match="--place"):
        parse_slot("a,b")


def test_layout_describes_the_source_rack_for_the_tube_finder(tmp_path):
    rack = {"T_base_rack": np.eye(4).tolist(), "size_m": [0.2, 0.1, 0.05], "depth_m": 0.04, "rows": 2, "cols": 5,
            "pitch_m": 0.024}
    path = tmp_path / "layout.yaml"
    square = {**rack, "hole_side_m": 0.019, "tube_radius_range_m": [0.006, 0.009]}
    path.write_text(yaml.safe_dump({"racks": {"source": square, "destination": rack}}))
    layout = read_layout(path)
    described = layout.source.description()
    assert (described.rows, described.cols, described.pitch_m) == (2, 5, 0.024)
    assert described.hole_radius_m == pytest.approx(0.0095) and described.tube_radius_m == (0.006, 0.009)
    plain = layout.destination.description()  # no hole size given: the finder's defaults, within the pitch
    assert 0 < plain.hole_radius_m < 0.012 and plain.tube_radius_m[1] <= plain.hole_radius_m
    for bad in ({"hole_side_m": 0.03}, {"tube_radius_range_m": [0.009, 0.006]}, {"tube_radius_range_m": [0.006]}):
        path.write_text(yaml.safe_dump({"racks": {"source": {**rack, **bad}, "destination": rack}}))
        with pytest.raises(InputError, match="rack 'source'"):
            read_layout(path)


def tube(tube_id, top, tilt=0.0, slot=("source", 0, 0)):
    return {"id": tube_id, "top_centre_m": list(top), "tilt_rad": tilt, "outer_radius_m": 0.007,
            "slot": {"rack": slot[0], "row": slot[1], "col": slot[2]} if slot else None}


def record(ok, cause, error_m=0.002):
    return {"ok": ok, "cause": cause, "attempts": [{"true_tube": {"id": "a", "top_error_m": error_m},
                                                    "timings_s": {}}]}


def test_failure_classes_follow_the_world():
    before = [tube("a", (0, 0, 0.1)), tube("b", (0.02, 0, 0.1))]
    placed = [tube("a", (0.3, -0.3, 0.1), slot=("destination", 0, 0)), tube("b", (0.02, 0, 0.1))]
    assert classify(record(True, None), before, placed) == "success"
    assert classify(record(False, "not_detected"), before, before) == "not_detected"
    assert classify(record(False, "fault"), before, before) == "fault"
    knocked = [tube("a", (0, 0, 0.1)), tube("b", (0.05, 0, 0.02), tilt=1.4, slot=None)]
    assert classify(record(False, "no_object"), before, knocked) == "knocked_over"
    pushed = [tube("a", (0, 0, 0.1)), tube("b", (0.026, 0, 0.1))]
    assert classify(record(False, "no_object"), before, pushed) == "collision"
    assert classify(record(False, "no_object", error_m=0.02), before, before) == "detection_off"
    assert classify(record(True, None), before, before) == "slipped"


def test_resumed_trials_skip_the_logged_picks_and_report_the_whole_log(tmp_path):
    assert pending_picks(3, 5, ["raw", "fdc"], {(5, "raw"), (5, "fdc"), (6, "fdc")}) == [(1, 6, ["raw"]),
                                                                                          (2, 7, ["raw", "fdc"])]
    for seed, method, outcome in ((5, "raw", "success"), (5, "fdc", "collision"), (6, "raw", "success"),
                                  (6, "fdc", "success"), (9, "raw", "slipped")):
        append_record(tmp_path / "outcomes.jsonl", {"trial": seed - 5, "seed": seed, "method": method,
                                                    "outcome": outcome, "record": record(outcome == "success", None)})
    # Every requested pick is logged, so no cell starts (nothing listens on this host) and the log is the table.
    summaries = run_trials("127.0.0.1", 2, 5, ["raw", "fdc"], None, tmp_path, resume=True)
    by_method = {s["method"]: s for s in summaries}
    assert (by_method["raw"]["trials"], by_method["raw"]["successes"]) == (2, 2)  # seed 9 is outside the request
    assert (by_method["fdc"]["trials"], by_method["fdc"]["failures"]) == (2, {"collision": 1})


def test_a_resume_counts_only_the_picks_of_its_own_views_setting(tmp_path):
    for views, outcome in (("1", "success"), ("auto", "collision")):
        append_record(tmp_path / "outcomes.jsonl", {"trial": 0, "seed": 5, "method": "raw", "views": views,
                                                    "outcome": outcome, "record": record(outcome == "success", None)})
    for views, expected in (("1", (1, 1)), ("auto", (1, 0))):
        summary = run_trials("127.0.0.1", 1, 5, ["raw"], None, tmp_path, resume=True, views=views)[0]
        assert (summary["trials"], summary["successes"]) == expected


def test_paired_trials_get_mcnemars_exact_test(tmp_path):
    picks = [(seed, "learned", "success") for seed in range(11)]  # cell 10 has no geometric pick: not paired
    picks += [(seed, "geometric", "success" if seed < 2 else "collision") for seed in range(10)]
    for seed, method, outcome in picks:
        append_record(tmp_path / "outcomes.jsonl", {"trial": seed, "seed": seed, "method": method, "outcome": outcome,
                                                    "record": record(outcome == "success", None)})
    test = paired_test(tmp_path / "outcomes.jsonl", "learned", "geometric")
    assert (test["cells"], test["both"], test["only_a"], test["only_b"], test["neither"]) == (10, 2, 8, 0, 0)
    assert abs(test["p_value"] - 2 * 0.5 ** 8) < 1e-12  # 8 discordant cells, all one way
    assert paired_test(tmp_path / "outcomes.jsonl", "learned", "oracle") is None


def test_two_runs_are_compared_pick_by_pick(tmp_path):
    runs = {"a": ((1, "oracle", "success"), (2, "oracle", "slipped"), (3, "oracle", "success")),
            "b": ((1, "oracle", "success"), (2, "oracle", "success"), (4, "oracle", "collision"))}
    for name, picks in runs.items():
        for seed, method, outcome in picks:
            append_record(tmp_path / name, {"seed": seed, "method": method, "outcome": outcome})
    assert outcome_changes(tmp_path / "a", tmp_path / "b") == (2, [(2, "oracle", "slipped", "success")])


def test_wilson_interval_brackets_the_rate():
    low, high = wilson_interval(93, 100)
    assert 0.85 < low < 0.93 < high < 0.97
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def test_plan_segments_become_streams_and_gripper_actions():
    from grasp.motion.planner import MotionPlan

    motion = MotionPlan(True, "", np.zeros(6))
    runs = arm_runs([("approach", motion), ("descent", motion), ("close", 0.5), ("lift", motion), ("open", 0.5)])
    assert [kind for kind, _ in runs] == ["move", "close", "move", "open"]
    assert [name for name, _ in runs[0][1]] == ["approach", "descent"]


def test_streams_start_where_the_arm_is():
    from grasp.pick.errors import PickFailed
    from grasp.pick.execute import joined_from

    times = np.arange(50) * 0.008
    q = (0.02 * (0.5 - 0.5 * np.cos(np.pi * times / times[-1])))[:, None] * np.ones(6)  # from rest to rest
    actual = q[0] - 0.003
    joined_times, joined = joined_from(actual, times, q)
    assert np.allclose(joined[0], actual) and np.allclose(joined[-1], q[-1])
    speeds = np.diff(joined, axis=0) / 0.008
    assert np.all(np.diff(joined_times) > 0) and np.abs(np.diff(speeds, axis=0) / 0.008).max() < 1.4
    with pytest.raises(PickFailed, match="from where the plan starts"):
        joined_from(q[0] - 0.05, times, q)


def test_a_relook_keeps_its_own_targets_and_takes_the_better_measured_obstacles():
    T_base_cam = make_transform(np.diag([1.0, -1.0, -1.0]), [0.1, -0.4, 0.5])

    def seen(tops):
        detected = tops_in_base(tops, T_base_cam, np.eye(4), INTRINSICS, np.zeros(3), np.zeros(3))
        return [replace(t, index=i) for i, t in enumerate(detected)]

    # Earlier view: A measured (height sigma 2 mm), B trusted, C seen only here.
    earlier = seen([replace(top_at(0.0, 0.0, 0.30), height_sigma_m=0.002), top_at(0.04, 0.0, 0.32),
                    top_at(0.08, 0.0, 0.31)])
    # Later view: B again (a target), A as an unended silhouette (sigma 5 cm, its top 3 cm off).
    later = seen([top_at(0.0402, 0.0, 0.32), replace(top_at(0.0003, 0.0, 0.27), height_sigma_m=0.05)])
    merged = merge_views(Perception(None, earlier, 0.0, 0.0), Perception(None, later[:1], 0.0, 0.0, later[1:]))
    assert merged.tubes == later[:1]  # the targets are the later view's own
    by_x = sorted(merged.uncertain, key=lambda t: t.top_base_m[0])
    assert len(by_x) == 2  # A (once) and C; B is not repeated
    assert np.allclose(by_x[0].top_base_m, earlier[0].top_base_m) and by_x[0].index == later[1].index
    assert np.allclose(by_x[1].top_base_m, earlier[2].top_base_m)
    assert len({t.name for t in merged.obstacles}) == 3
