"""`grasp locate-tubes` on views of the simulated cell's source rack recorded with grasp.tubes.recorded_views: every
hole listed, tubes found near their true holes, and one clean line (exit 2) for each kind of bad input."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
import yaml

import cli
from calib.camera_file import camera_info_mapping
from calib.files import dump_yaml
from calib.transforms import invert, nested_list, to_ur_pose
from conftest import assert_clean_input_error, run_cli
from grasp.kinematics import UR5, URKinematics
from grasp.tubes.recorded_views import RecordedView, read_views, write_views
from sim.cell.render import render_frame
from sim.cell.world import draw_world
from sim.tube_scenes import camera_intrinsics
from test_tube_multiview import look_at

SEED, SIZE_PX = 7, (320, 240)
VIEWS = (("a", -60.0, 70.0), ("b", -120.0, 70.0))  # name, azimuth and elevation (deg) about the rack's centre
DISTANCE_M = 0.40
Q_HOME = np.array([-1.6, -1.9, 1.9, -1.6, -1.6, 0.0])  # rad: the IK solutions' reference, the arm over the table
DISTORTION = np.array([-0.12, 0.05, 0.001, -0.001, 0.0])  # a lens's plumb_bob coefficients, for the undistortion


def camera_yaml(path, intrinsics, distortion=np.zeros(5)):
    """A ROS camera.yaml of the intrinsics (px) with the given distortion."""
    path.write_text(dump_yaml(camera_info_mapping(intrinsics.matrix(), distortion,
                                                  (intrinsics.width_px, intrinsics.height_px), "plumb_bob")))
    return path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A recorded set: the world, its folder (views, layout.yaml), camera.yaml and handeye.yaml of the true mount."""
    world = draw_world(SEED)
    root = tmp_path_factory.mktemp("recorded")
    intrinsics = camera_intrinsics(SIZE_PX)
    tube_poses = [(t, world.start_pose(t)) for t in world.tubes]
    centre = world.source.T_base_rack[:3, 3]
    kinematics = URKinematics(UR5)
    rng = np.random.default_rng(SEED)
    views = []
    for number, (name, azimuth, elevation) in enumerate(VIEWS, 1):
        a, e = np.radians(azimuth), np.radians(elevation)
        eye = centre + DISTANCE_M * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        T_base_cam = look_at(eye, centre)
        frame = render_frame(world, tube_poses, T_base_cam, intrinsics, rng)
        T_base_ee = T_base_cam @ invert(world.T_ee_cam)
        q = kinematics.ik_closest(T_base_ee, Q_HOME)
        assert q is not None, f"view {name} is out of the UR5's reach"
        views.append(RecordedView(name, number, 0.5 * number, frame.rgb, frame.depth_m, q, T_base_ee))
    frames = root / "frames"
    write_views(frames, views, robot="ur5")
    (frames / "layout.yaml").write_text(yaml.safe_dump({"racks": {r.name: r.describe() for r in world.racks}}))
    camera = camera_yaml(root / "camera.yaml", intrinsics)
    handeye = root / "handeye.yaml"
    handeye.write_text(dump_yaml({
        "setup": "eye-in-hand", "T_ee_cam": nested_list(world.T_ee_cam),
        "T_base_board": nested_list(world.T_base_board),
        "board": {"type": "checkerboard", "inner_corners": [9, 7], "square_size_m": 0.02},
        "uncertainty_1sigma": {"translation_mm": [0.3, 0.3, 0.3], "rotation_deg": [0.03, 0.03, 0.03]}}))
    return world, frames, camera, handeye


@pytest.fixture
def copied(recorded, tmp_path):
    """A private copy of the recorded set's folder: (folder, camera.yaml, handeye.yaml)."""
    _, frames, camera, handeye = recorded
    folder = tmp_path / "frames"
    shutil.copytree(frames, folder)
    return folder, camera, handeye


def true_tops_xy(world) -> dict:
    """(row, col) -> where the top of the tube standing there is, horizontally (base, m)."""
    tops = {}
    for tube in world.tubes:
        T = world.start_pose(tube)
        _, row, col = world.start_slots[tube.id]
        tops[row, col] = (T[:3, 3] + T[:3, 2] * tube.length_m)[:2]
    return tops


def test_locate_tubes_lists_every_hole_and_finds_tubes_at_their_true_holes(recorded):
    world, frames, camera, handeye = recorded
    proc = run_cli("locate-tubes", "--frames", frames, "--intrinsics", camera, "--handeye", handeye,
                   "--method", "geometric", "--json", script="grasp")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["views"] == [name for name, *_ in VIEWS] and result["method"] == "geometric"
    rack = world.source
    assert sorted((h["row"], h["col"]) for h in result["holes"]) == [(r, c) for r in range(rack.rows)
                                                                      for c in range(rack.cols)]
    truth = true_tops_xy(world)
    present = [h for h in result["holes"] if h["present"]]
    near = [h for h in present if (h["row"], h["col"]) in truth
            and np.hypot(*(np.array(h["top_base_m"][:2]) - truth[h["row"], h["col"]])) < 0.003]
    print(f"\n{len(truth)} tubes; {len(present)} holes declared occupied, {len(near)} of them within 3 mm "
          f"horizontally of the true top")
    assert len(near) >= 2
    bad = [h for h in present if not (h["sigma_horizontal_m"] > 0 and set(h["view_weights"]) <= {"a", "b"})]
    assert not bad, [(h["sigma_horizontal_m"], h["view_weights"]) for h in bad]


def test_the_table_names_the_holes_with_a_tube_and_counts_the_empty_ones(copied, capsys):
    folder, camera, handeye = copied
    edit_frames(folder, lambda data: data.update(frames=data["frames"][:1]))  # one view: a tube needs no second
    code = cli.grasp_main(["locate-tubes", "--frames", str(folder), "--intrinsics", str(camera), "--handeye",
                           str(handeye), "--method", "geometric", "--layout", str(folder / "layout.yaml")])
    out = capsys.readouterr().out
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("views a (geometric cues): ") and "of 50 holes hold a tube" in lines[0]
    held = int(lines[0].split(" cues): ")[1].split(" of ")[0])
    assert held > 0 and lines[1].split()[:3] == ["row", "col", "x"]
    assert len(lines) == 2 + held + 1 and all(line.endswith(tuple("0123456789")) for line in lines[2:-1])
    assert lines[-1].startswith(f"{50 - held} empty holes")


def test_a_flange_pose_alone_gives_the_same_view(copied):
    folder, camera, handeye = copied
    before = {view.name: view.T_base_ee for view, _ in read_views(folder, camera, handeye)}
    data = yaml.safe_load((folder / "frames.yaml").read_text())
    for entry in data["frames"]:
        entry["flange_pose"] = [float(v) for v in to_ur_pose(np.array(entry.pop("T_base_ee")))]
        del entry["q_rad"]
    (folder / "frames.yaml").write_text(yaml.safe_dump(data))
    after = read_views(folder, camera, handeye)
    assert [v.name for v, _ in after] == ["a", "b"]
    for view, frame in after:
        assert np.allclose(view.T_base_ee, before[view.name], atol=1e-9)
        assert view.frame is frame and view.robot_sigma_m == 1e-4 and view.handeye_sigma_m == pytest.approx(3e-4)


def test_a_view_without_a_pose_is_not_written(tmp_path):
    view = RecordedView("a", 1, 0.5, np.zeros((240, 320, 3), np.uint8), np.zeros((240, 320)), None, None)
    with pytest.raises(ValueError, match="views a: give q_rad or T_base_ee"):
        write_views(tmp_path / "out", [view])
    assert not (tmp_path / "out").exists()


def test_images_taken_through_a_distorting_lens_are_undistorted(copied, tmp_path):
    folder, camera, handeye = copied
    intrinsics = read_views(folder, camera, handeye)[0][0].intrinsics
    K = intrinsics.matrix()
    rows, cols = np.mgrid[0:intrinsics.height_px, 0:intrinsics.width_px].astype(np.float32)
    # The pinhole image: smooth waves of 32 px in colour (resampled without loss), a depth ramp of 5 mm a column.
    waves = 110 + 90 * np.sin(2 * np.pi * cols / 32) * np.sin(2 * np.pi * rows / 32)
    pinhole_rgb = np.repeat(np.round(waves).astype(np.uint8)[..., None], 3, axis=2)
    pinhole_depth = (0.5 + 0.005 * cols).astype(np.float32)
    captured = np.stack([cols.ravel(), rows.ravel()], -1)[:, None]
    ideal = cv2.undistortPoints(captured, K, DISTORTION, P=K).reshape(*rows.shape, 2)
    lens_rgb = cv2.remap(pinhole_rgb, ideal[..., 0], ideal[..., 1], cv2.INTER_LINEAR)  # what the lens shows
    lens_depth = cv2.remap(pinhole_depth, ideal[..., 0], ideal[..., 1], cv2.INTER_NEAREST)
    cv2.imwrite(str(folder / "images" / "a.png"), lens_rgb)
    cv2.imwrite(str(folder / "depth" / "a.png"), np.round(lens_depth * 1000).astype(np.uint16))
    frame = read_views(folder, camera_yaml(tmp_path / "lens.yaml", intrinsics, DISTORTION), handeye)[0][1]
    inner = (slice(24, -24), slice(32, -32))

    def rgb_off(image):  # mean grey-level difference from the pinhole image
        return float(np.mean(np.abs(image[inner].astype(int) - pinhole_rgb[inner])))

    def depth_off(depth):  # median depth difference (m)
        return float(np.median(np.abs(depth[inner] - pinhole_depth[inner])))

    print(f"\noff the pinhole image: {rgb_off(lens_rgb):.1f} / {rgb_off(frame.rgb):.1f} grey levels, "
          f"{1000 * depth_off(lens_depth):.1f} / {1000 * depth_off(frame.raw_depth):.1f} mm (as captured / "
          f"undistorted)")
    assert rgb_off(frame.rgb) < 0.1 * rgb_off(lens_rgb)
    assert depth_off(frame.raw_depth) < 0.002 < depth_off(lens_depth)


def locate(capsys, folder, camera, handeye, *extra) -> str:
    """Run `grasp locate-tubes` in this process on bad input: the one stderr line of its exit 2."""
    code = cli.grasp_main(["locate-tubes", "--frames", str(folder), "--intrinsics", str(camera), "--handeye",
                           str(handeye), "--method", "geometric", *map(str, extra)])
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in captured.err, (code, captured.err)
    return lines[0]


def edit_frames(folder, change) -> None:
    """Apply change(mapping) to the folder's frames.yaml."""
    data = yaml.safe_load((folder / "frames.yaml").read_text())
    change(data)
    (folder / "frames.yaml").write_text(yaml.safe_dump(data))


def test_a_folder_without_frames_yaml_is_one_line_in_a_real_process(copied):
    folder, camera, handeye = copied
    (folder / "frames.yaml").unlink()
    proc = run_cli("locate-tubes", "--frames", folder, "--intrinsics", camera, "--handeye", handeye,
                   "--method", "geometric", script="grasp")
    assert_clean_input_error(proc, str(folder / "frames.yaml"), "frames file not found")


def test_no_frames_listed(copied, capsys):
    folder, camera, handeye = copied
    edit_frames(folder, lambda data: data.update(frames=[]))
    line = locate(capsys, folder, camera, handeye)
    assert "frames.yaml" in line and "no frames listed" in line


def test_a_frame_without_a_pose(copied, capsys):
    folder, camera, handeye = copied

    def strip(data):
        del data["frames"][1]["q_rad"], data["frames"][1]["T_base_ee"]

    edit_frames(folder, strip)
    line = locate(capsys, folder, camera, handeye)
    assert "frames.yaml" in line and "frame 2 (b.png): no pose" in line


@pytest.mark.parametrize("change, cause", [
    (lambda data: data.update(robot="ur10"), "robot must be one of ur5, ur5e, got 'ur10'"),
    (lambda data: data.update(robot=["ur5"]), "robot must be one of ur5, ur5e, got ['ur5']"),
    (lambda data: data["frames"][1].update(image="a.png"), "frame 2: image a.png is listed twice"),
    (lambda data: data["frames"][0].pop("image"), "frame 1: needs `image`"),
])
def test_a_malformed_frames_yaml(copied, capsys, change, cause):
    folder, camera, handeye = copied
    edit_frames(folder, change)
    line = locate(capsys, folder, camera, handeye)
    assert "frames.yaml" in line and cause in line


def test_an_eye_to_hand_calibration(copied, capsys, tmp_path):
    folder, camera, _ = copied
    handeye = tmp_path / "handeye.yaml"
    handeye.write_text(dump_yaml({
        "setup": "eye-to-hand", "T_base_cam": nested_list(np.eye(4)), "T_ee_board": nested_list(np.eye(4)),
        "board": {"type": "checkerboard", "inner_corners": [9, 7], "square_size_m": 0.02}}))
    line = locate(capsys, folder, camera, handeye)
    assert str(handeye) in line and "need an eye-in-hand calibration, this one is eye-to-hand" in line


@pytest.mark.parametrize("key, value, cause", [
    ("q_rad", [0.1, 0.2, 0.3, 0.4, 0.5], "q_rad must be 6 numbers"),
    ("T_base_ee", [[float("nan")] * 4] * 4, "T_base_ee holds non-finite numbers"),
    ("T_base_ee", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], "T_base_ee must be 4 x 4 numbers"),
    ("T_base_ee", [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "T_base_ee is not a rigid transform"),
    ("flange_pose", ["x", 0, 0, 0, 0, 0], "flange_pose holds malformed numbers"),
])
def test_a_pose_of_the_wrong_shape_or_not_finite(copied, capsys, key, value, cause):
    folder, camera, handeye = copied
    edit_frames(folder, lambda data: data["frames"][0].update({key: value}))
    line = locate(capsys, folder, camera, handeye)
    assert "frames.yaml" in line and f"frame 1 (a.png): {cause}" in line


def test_joint_angles_that_disagree_with_the_flange_pose(copied, capsys):
    folder, camera, handeye = copied

    def turn_wrist(data):
        data["frames"][0]["q_rad"][5] += 0.05

    edit_frames(folder, turn_wrist)
    line = locate(capsys, folder, camera, handeye)
    assert "frames.yaml" in line and "q_rad and T_base_ee disagree by" in line and "0.0500 rad" in line


@pytest.mark.parametrize("damage, cause", [("delete", "RGB image not found"), ("garble", "cannot decode RGB image")])
def test_a_listed_image_missing_or_unreadable(copied, capsys, damage, cause):
    folder, camera, handeye = copied
    image = folder / "images" / "b.png"
    image.unlink() if damage == "delete" else image.write_bytes(b"not a png at all")
    line = locate(capsys, folder, camera, handeye)
    assert line == f"error: {image}: {cause}"


def test_a_depth_image_of_another_size_than_its_colour_image(copied, capsys):
    folder, camera, handeye = copied
    depth = folder / "depth" / "a.png"
    cv2.imwrite(str(depth), np.full((120, 160), 500, np.uint16))
    line = locate(capsys, folder, camera, handeye)
    assert str(folder / "images" / "a.png") in line and str(depth) in line and "160x120" in line


def test_images_of_another_size_than_the_intrinsics(copied, capsys, tmp_path):
    folder, _, handeye = copied
    camera = camera_yaml(tmp_path / "camera_640.yaml", camera_intrinsics((640, 480)))
    line = locate(capsys, folder, camera, handeye)
    assert str(folder / "images" / "a.png") in line and "they are for 640x480 px but the image is 320x240" in line


def test_no_layout_given_nor_beside_the_frames(copied, capsys):
    folder, camera, handeye = copied
    (folder / "layout.yaml").unlink()
    line = locate(capsys, folder, camera, handeye)
    assert str(folder / "layout.yaml") in line and "give --layout" in line
    line = locate(capsys, folder, camera, handeye, "--layout", folder / "none.yaml")
    assert str(folder / "none.yaml") in line and "layout file not found" in line
