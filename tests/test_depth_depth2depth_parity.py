"""The global optimisation against ClearGrasp's depth2depth sample: the C++ solver's expected output."""

from __future__ import annotations

import cv2
import h5py
import numpy as np
import pytest

from conftest import shared_data
from grasp.depth.camera import Intrinsics
from grasp.depth.global_opt import optimise_depth

PARITY_LIMIT_M = 0.0005


@pytest.fixture(scope="module")
def sample():
    """Input depth, stored normals (depth2depth axis order), occlusion weight, expected output, intrinsics."""
    folder = shared_data("depth2depth_sample")
    read = lambda name, scale: cv2.imread(str(folder / name), cv2.IMREAD_UNCHANGED).astype(np.float64) / scale  # noqa
    with h5py.File(folder / "normals.h5", "r") as stream:
        stored = stream["result"][()]
    # depth2depth numbers rows from the bottom of the image: its cy = 72 is OpenCV row 143 - 72 = 71
    intrinsics = Intrinsics(185.0, 185.0, 128.0, 143.0 - 72.0, 256, 144)
    return (read("input-depth.png", 4000), stored, read("occlusion-weight.png", 1000),
            read("expected-output-depth.png", 4000), intrinsics)


def restored_normals(stored: np.ndarray) -> np.ndarray:
    """The file holds (x, -z, y) of (x right, y up, z toward camera): swap channels 1 and 2, negate the new z."""
    return np.stack([stored[0], stored[2], -stored[1]], axis=-1)


def test_reproduces_the_cpp_solver_to_half_a_millimetre(sample):
    depth, stored, weight, expected, intrinsics = sample
    result = optimise_depth(depth, restored_normals(stored), weight, intrinsics)
    mae = float(np.mean(np.abs(result - expected)))
    holes = depth == 0
    in_holes = float(np.mean(np.abs(result - expected)[holes]))
    print(f"\ndepth2depth parity: MAE {1000 * mae:.3f} mm over all pixels, {1000 * in_holes:.3f} mm in the "
          f"{100 * holes.mean():.0f} % unobserved pixels (limit {1000 * PARITY_LIMIT_M} mm)")
    assert mae <= PARITY_LIMIT_M
    assert np.max(np.abs(result - expected)[~holes]) < 0.01  # observed pixels stay near their measurement


def test_pcg_and_direct_solvers_agree(sample):
    depth, stored, weight, _, intrinsics = sample
    normals = restored_normals(stored)
    pcg = optimise_depth(depth, normals, weight, intrinsics, method="pcg")
    direct = optimise_depth(depth, normals, weight, intrinsics, method="direct")
    assert np.max(np.abs(pcg - direct)) < 1e-6


def test_the_normal_convention_matters(sample):
    """Reading the normals without depth2depth's channel swap costs centimetres in the holes."""
    depth, stored, weight, expected, intrinsics = sample
    wrong = optimise_depth(depth, np.moveaxis(stored, 0, -1), weight, intrinsics)
    assert np.mean(np.abs(wrong - expected)[depth == 0]) > 0.01
