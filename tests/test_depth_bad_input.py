"""Bad input to `grasp complete` and `grasp eval-depth`: one line naming the file and the cause, exit 2, no output."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from conftest import REPO, assert_clean_input_error, run_cli
from grasp.depth.images import write_exr

SCENES = REPO / "data" / "tube_scenes"
FRAME = "000000000"


@pytest.fixture()
def frame(tmp_path):
    """A copy of one sample scene's RGB, raw depth and intrinsics."""
    for name in (f"{FRAME}-transparent-rgb-img.jpg", f"{FRAME}-transparent-depth-img.exr", "camera_intrinsics.yaml"):
        shutil.copy(SCENES / name, tmp_path / name)
    return tmp_path


def complete(folder, depth=None, rgb=None, intrinsics=None):
    """Run `grasp complete` on the frame in folder, with some of its files replaced."""
    out = folder / "out.exr"
    proc = run_cli("complete", "--rgb", rgb or folder / f"{FRAME}-transparent-rgb-img.jpg",
                   "--depth", depth or folder / f"{FRAME}-transparent-depth-img.exr",
                   "--intrinsics", intrinsics or folder / "camera_intrinsics.yaml", "--out", out,
                   script="grasp", timeout=120)
    return proc, out


def test_rgb_and_depth_of_different_sizes(frame):
    small = frame / "small.png"
    cv2.imwrite(str(small), np.zeros((100, 100, 3), np.uint8))
    proc, out = complete(frame, rgb=small)
    assert_clean_input_error(proc, "small.png", "100x100", "320x240")
    assert not out.exists()


def test_depth_in_millimetres(frame):
    mm = frame / "mm.exr"
    write_exr(mm, np.full((240, 320), 450.0, np.float32), half=False)
    proc, out = complete(frame, depth=mm)
    assert_clean_input_error(proc, "mm.exr", "millimetres")
    assert not out.exists()


@pytest.mark.parametrize("value, word", [(0.0, "zero"), (np.nan, "NaN")])
def test_all_zero_or_nan_depth(frame, value, word):
    bad = frame / "bad.npy"
    np.save(bad, np.full((240, 320), value, np.float32))
    proc, out = complete(frame, depth=bad)
    assert_clean_input_error(proc, "bad.npy", "no valid pixels", word)
    assert not out.exists()


def test_wrong_intrinsics(frame):
    wrong_size = frame / "hd.yaml"
    wrong_size.write_text("fx: 921\nfy: 921\ncx: 642\ncy: 359\nxres: 1280\nyres: 720\n")
    proc, out = complete(frame, intrinsics=wrong_size)
    assert_clean_input_error(proc, "hd.yaml", "wrong intrinsics", "1280x720")
    negative = frame / "negative.yaml"
    negative.write_text("fx: -300\nfy: 300\ncx: 160\ncy: 120\nxres: 320\nyres: 240\n")
    assert_clean_input_error(complete(frame, intrinsics=negative)[0], "negative.yaml", "focal lengths must be positive")
    assert not out.exists()


def test_malformed_dataset_folders(tmp_path):
    missing = run_cli("eval-depth", "--dataset", tmp_path / "nowhere", script="grasp", timeout=60)
    assert_clean_input_error(missing, "nowhere", "not found")
    for name in SCENES.iterdir():
        shutil.copy(name, tmp_path / name.name)
    (tmp_path / f"{FRAME}-mask.png").unlink()
    proc = run_cli("eval-depth", "--dataset", tmp_path, script="grasp", timeout=60)
    assert_clean_input_error(proc, str(tmp_path), f"frame {FRAME} has no mask", f"{FRAME}-mask.png")
    (tmp_path / "camera_intrinsics.yaml").unlink()
    assert_clean_input_error(run_cli("eval-depth", "--dataset", tmp_path, script="grasp", timeout=60),
                             "no camera_intrinsics.yaml")
