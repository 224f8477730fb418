"""`grasp complete` on a sample scene, with a camera.yaml and with ClearGrasp's camera_intrinsics.yaml."""

from __future__ import annotations

import json

import numpy as np

from calib.camera_file import camera_info_mapping
from calib.files import dump_yaml
from conftest import REPO, run_cli
from grasp.depth.camera import read_intrinsics
from grasp.depth.images import read_depth

SCENES = REPO / "data" / "tube_scenes"


def test_complete_writes_dense_depth(tmp_path):
    intrinsics = read_intrinsics(SCENES / "camera_intrinsics.yaml")
    camera_yaml = tmp_path / "camera.yaml"
    camera_yaml.write_text(dump_yaml(camera_info_mapping(intrinsics.matrix(), np.zeros(5),
                                                         (intrinsics.width_px, intrinsics.height_px), "plumb_bob")))
    assert read_intrinsics(camera_yaml) == intrinsics
    raw_path = SCENES / "000000002-transparent-depth-img.exr"
    for calibration, out in ((camera_yaml, tmp_path / "out.png"), (SCENES / "camera_intrinsics.yaml",
                                                                   tmp_path / "out.exr")):
        proc = run_cli("complete", "--rgb", SCENES / "000000002-transparent-rgb-img.jpg", "--depth", raw_path,
                       "--intrinsics", calibration, "--out", out, "--json", script="grasp", timeout=120)
        assert proc.returncode == 0, proc.stderr
        summary = json.loads(proc.stdout)
        assert summary["missing_before_px"] > 1000 and summary["missing_after_px"] == 0
        completed, raw = read_depth(out), read_depth(raw_path)
        assert completed.shape == raw.shape and np.all(completed > 0.1)
        kept = (raw > 0) & (np.abs(completed - raw) < 0.005)
        assert kept.mean() > 0.7  # the sensor's good depth survives
    assert np.allclose(read_depth(tmp_path / "out.png"), read_depth(tmp_path / "out.exr"), atol=0.0006)
