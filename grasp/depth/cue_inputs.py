"""What the cue network sees and what it says, as numpy: shared by training (grasp.learning) and inference
(grasp.depth.learned_cues) so both prepare frames the same way.

Input: 5 channels at the network's resolution: RGB scaled to [0, 1] and centred, the raw depth in metres scaled by
1/DEPTH_SCALE_M (0 where missing), and the depth-valid flag. Output: 7 channels: the transparent-mask logit, three
boundary-class logits (none, occlusion, contact: ClearGrasp's outline labels) and three normal components (x right,
y up, z toward the camera; normalised after the network).
"""

from __future__ import annotations

import cv2
import numpy as np

DEPTH_SCALE_M = 1.0
INPUT_CHANNELS = 5
OUTPUT_CHANNELS = 7
MASK, BOUNDARIES, NORMALS = slice(0, 1), slice(1, 4), slice(4, 7)
SIZE_MULTIPLE_PX = 32  # the network halves the resolution five times


def network_input(rgb: np.ndarray, raw_depth_m: np.ndarray | None) -> np.ndarray:
    """The C x H x W float32 input for an RGB uint8 image and its raw depth (m, 0 or NaN = missing), same size.
    raw_depth_m None runs the network on colour alone (both depth channels zero, as in training's depth dropout)."""
    if raw_depth_m is None:
        raw_depth_m = np.zeros(rgb.shape[:2], np.float32)
    depth = np.nan_to_num(np.asarray(raw_depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    depth = np.where((depth > 0.1) & (depth < 3.0), depth, 0.0)
    colour = rgb.astype(np.float32) / 255.0 - 0.5
    return np.concatenate([colour.transpose(2, 0, 1), (depth / DEPTH_SCALE_M)[None], (depth > 0)[None]],
                          0).astype(np.float32)


def network_size_px(width_px: int, height_px: int, target_width_px: int) -> tuple[int, int]:
    """(width, height) at which to run the network: target_width_px wide (aspect kept), both multiples of 32."""
    width = max(SIZE_MULTIPLE_PX, int(round(target_width_px / SIZE_MULTIPLE_PX)) * SIZE_MULTIPLE_PX)
    height = max(SIZE_MULTIPLE_PX, int(round(width * height_px / width_px / SIZE_MULTIPLE_PX)) * SIZE_MULTIPLE_PX)
    return width, height


def resize_frame(rgb: np.ndarray, raw_depth_m: np.ndarray, size_px: tuple[int, int]):
    """Colour (area/linear) and depth (nearest, so holes stay holes) resized to size_px = (width, height)."""
    interpolation = cv2.INTER_AREA if size_px[0] < rgb.shape[1] else cv2.INTER_LINEAR
    return (cv2.resize(rgb, size_px, interpolation=interpolation),
            cv2.resize(np.nan_to_num(raw_depth_m.astype(np.float32)), size_px, interpolation=cv2.INTER_NEAREST))


def sigmoid(x: np.ndarray) -> np.ndarray:
    """Logistic function."""
    return 1.0 / (1.0 + np.exp(-np.clip(x, -60, 60)))


def softmax(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Softmax along axis, computed on contiguous planes across that axis (reductions along a short strided axis,
    such as the 3 classes of an H x W x 3 image, are several times slower)."""
    planes = np.moveaxis(x, axis, 0).copy()
    e = np.exp(planes - planes.max(axis=0))
    return np.moveaxis(e / e.sum(axis=0), 0, axis)
