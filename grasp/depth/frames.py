"""An RGB-D frame to complete, with the ground truth of a data set when there is one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp.depth.camera import Intrinsics


@dataclass(frozen=True)
class GroundTruth:
    """Labels of a frame: depth (metres; NaN or 0 = invalid), the transparent-object mask (bool), normals
    (H x W x 3, x right / y up / z toward camera, or None) and ClearGrasp outline labels (uint8, or None)."""

    depth: np.ndarray
    mask: np.ndarray
    normals: np.ndarray | None = None
    outlines: np.ndarray | None = None


@dataclass(frozen=True)
class RgbdFrame:
    """Registered colour (H x W x 3 RGB uint8) and raw sensor depth (H x W metres, 0 = missing) with intrinsics."""

    name: str
    rgb: np.ndarray
    raw_depth: np.ndarray
    intrinsics: Intrinsics
    truth: GroundTruth | None = None
