"""Every bad input to `calib handeye` gets one clear line, exit 2, and leaves no output behind."""

from __future__ import annotations

import pytest
import yaml

from conftest import assert_clean_input_error, run_cli


def _handeye(images, poses, camera, out):
    return run_cli("handeye", "--poses", poses, "--images", images, "--intrinsics", camera, "--out", out)


def _edit_poses(poses_path, edit):
    data = yaml.safe_load(poses_path.read_text())
    edit(data["poses"])
    poses_path.write_text(yaml.safe_dump(data))
    return data["poses"]


def test_missing_pose_entry(handeye_copy, sample_camera_file, tmp_path):
    images, poses = handeye_copy
    removed = []
    _edit_poses(poses, lambda p: removed.append(p.pop(4)["image"]))
    out = tmp_path / "he.yaml"
    assert_clean_input_error(_handeye(images, poses, sample_camera_file, out), "poses.yaml",
                             "missing or extra pose entries", removed[0])
    assert not out.exists() and not (tmp_path / "he_report.png").exists()


def test_extra_pose_entry(handeye_copy, sample_camera_file, tmp_path):
    images, poses = handeye_copy
    _edit_poses(poses, lambda p: p.append(dict(p[0], image="ghost.png")))
    assert_clean_input_error(_handeye(images, poses, sample_camera_file, tmp_path / "he.yaml"),
                             "pose(s) without image", "ghost.png")


def test_duplicate_names(handeye_copy, sample_camera_file, tmp_path):
    images, poses = handeye_copy
    _edit_poses(poses, lambda p: p.append(dict(p[2])))
    assert_clean_input_error(_handeye(images, poses, sample_camera_file, tmp_path / "he.yaml"), "appears twice")


@pytest.mark.parametrize(
    "entry, cause",
    [
        ({"tcp_pose": [0.1, "abc", 0.3, 0, 0, 0]}, "malformed numbers"),
        ({"tcp_pose": [0.1, 0.2, 0.3]}, "list of 6 numbers"),
        ({"T_base_ee": [[1.1, 0, 0, 0.1], [0, 1, 0, 0.2], [0, 0, 1, 0.3], [0, 0, 0, 1]]}, "not orthonormal"),
        ({"T_base_ee": [[-1, 0, 0, 0.1], [0, 1, 0, 0.2], [0, 0, 1, 0.3], [0, 0, 0, 1]]}, "not orthonormal"),
        ({"tcp_pose": [450.0, -120.0, 300.0, 3.1, 0, 0]}, "millimetres"),
        ({"position": [0.1, 0.2, 0.3], "quaternion": [0, 0, 0, 2]}, "unit length"),
        ({"position": [0.1, 0.2, 0.3]}, "needs a quaternion"),
    ],
)
def test_malformed_pose(handeye_copy, sample_camera_file, tmp_path, entry, cause):
    images, poses = handeye_copy

    def edit(p):
        name = p[1]["image"]
        p[1] = dict(entry, image=name)

    _edit_poses(poses, edit)
    assert_clean_input_error(_handeye(images, poses, sample_camera_file, tmp_path / "he.yaml"), "poses.yaml", cause)


def test_intrinsics_for_another_image_size(handeye_copy, sample_camera_file, tmp_path):
    images, poses = handeye_copy
    data = yaml.safe_load(sample_camera_file.read_text())
    data["image_width"], data["image_height"] = 1280, 720
    camera = tmp_path / "camera_1280.yaml"
    camera.write_text(yaml.safe_dump(data))
    assert_clean_input_error(_handeye(images, poses, camera, tmp_path / "he.yaml"), "camera_1280.yaml",
                             "1280x720", "640x480")


def test_garbled_intrinsics(handeye_copy, tmp_path):
    images, poses = handeye_copy
    camera = tmp_path / "camera.yaml"
    camera.write_text("image_width: 640\nimage_height: [\n")
    assert_clean_input_error(_handeye(images, poses, camera, tmp_path / "he.yaml"), "camera.yaml", "malformed")


def test_fewer_than_three_usable_views(handeye_copy, sample_camera_file, tmp_path):
    images, poses = handeye_copy
    keep = sorted(p.name for p in images.iterdir())[:2]
    for path in images.iterdir():
        if path.name not in keep:
            path.unlink()
    _edit_poses(poses, lambda p: p.__setitem__(slice(None), [e for e in p if e["image"] in keep]))
    assert_clean_input_error(_handeye(images, poses, sample_camera_file, tmp_path / "he.yaml"),
                             "only 2 usable view")


def test_missing_pose_file(handeye_copy, sample_camera_file, tmp_path):
    images, _ = handeye_copy
    assert_clean_input_error(_handeye(images, tmp_path / "nope.yaml", sample_camera_file, tmp_path / "he.yaml"),
                             "nope.yaml", "not found")
