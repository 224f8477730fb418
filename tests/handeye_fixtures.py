"""Fixtures shared by the hand-eye tests: the sample set and a camera file calibrated from the sample boards."""

from __future__ import annotations

import shutil

import pytest
import yaml

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.camera_file import camera_info_mapping
from calib.files import dump_yaml
from calib.intrinsics.pipeline import calibrate_from_images
from calib.intrinsics.records import write_intrinsics_outputs
from conftest import SAMPLE_BOARDS

HANDEYE_SAMPLES = SAMPLE_BOARDS / "handeye"


@pytest.fixture(scope="session")
def sample_camera_file(tmp_path_factory):
    """camera.yaml from `calib intrinsics` on the embedded intrinsics sample set (the demo's own first step)."""
    folder = tmp_path_factory.mktemp("camera")
    run = calibrate_from_images(SAMPLE_BOARDS / "intrinsics", load_board(DEFAULT_BOARD_FILE))
    camera_path, _ = write_intrinsics_outputs(run, folder / "camera.yaml")
    return camera_path


@pytest.fixture(scope="session")
def true_camera_file(tmp_path_factory, handeye_truth):
    """camera.yaml with the simulated camera's exact intrinsics: isolates the hand-eye solve from intrinsics error."""
    path = tmp_path_factory.mktemp("true_camera") / "camera_true.yaml"
    mapping = camera_info_mapping(handeye_truth["camera_matrix"], handeye_truth["distortion_coefficients"],
                                  (640, 480), "plumb_bob")
    path.write_text(dump_yaml(mapping))
    return path


@pytest.fixture(scope="session")
def handeye_truth():
    return yaml.safe_load((HANDEYE_SAMPLES / "ground_truth.yaml").read_text())


@pytest.fixture()
def handeye_copy(tmp_path):
    """A writable copy of the hand-eye sample set: (images folder, poses file)."""
    shutil.copytree(HANDEYE_SAMPLES / "images", tmp_path / "images")
    shutil.copy(HANDEYE_SAMPLES / "poses.yaml", tmp_path / "poses.yaml")
    return tmp_path / "images", tmp_path / "poses.yaml"


@pytest.fixture(scope="session")
def calibrated_cell(tmp_path_factory, sample_camera_file):
    """camera.yaml and handeye.yaml as `calib demo` makes them, in a folder of their own (copy before editing)."""
    from calib.handeye.pipeline import calibrate_handeye
    from calib.handeye.records import write_handeye_outputs

    folder = tmp_path_factory.mktemp("cell")
    camera = folder / "camera.yaml"
    shutil.copy(sample_camera_file, camera)
    run = calibrate_handeye(HANDEYE_SAMPLES / "poses.yaml", camera, load_board(DEFAULT_BOARD_FILE),
                            images=HANDEYE_SAMPLES / "images")
    handeye, _ = write_handeye_outputs(run, folder / "handeye.yaml", camera)
    return camera, handeye


def copy_calibration(camera, handeye, folder):
    """Copy a calibration into folder as camera.yaml and handeye.yaml, with the camera model refined beside the
    hand-eye file when there is one; returns the two copies' paths."""
    copies = (folder / "camera.yaml", folder / "handeye.yaml")
    shutil.copy(camera, copies[0])
    shutil.copy(handeye, copies[1])
    for refined in handeye.parent.glob("*.refined.yaml"):
        shutil.copy(refined, folder / refined.name)
    return copies


@pytest.fixture()
def cell_copy(tmp_path, calibrated_cell):
    """A private copy of the calibrated cell's files: (camera.yaml, handeye.yaml)."""
    return copy_calibration(*calibrated_cell, tmp_path)
