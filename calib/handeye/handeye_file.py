"""Reading handeye.yaml back: the calibrated chain, its set-up, board and provenance."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calib.boards import board_from_description
from calib.errors import InputError
from calib.files import load_mapping, sha256_file
from calib.handeye.chain import CHAIN_NAMES
from calib.transforms import orthonormality_error

ORTHONORMAL_TOLERANCE = 1e-6


@dataclass(frozen=True)
class HandEyeCalibration:
    """A calibrated chain Y = A_i X C_i (see calib.handeye.chain) as stored in handeye.yaml; `training_images` maps
    the names of the images it was solved from to their sha256 (empty for pose-only data)."""

    setup: str
    X: np.ndarray
    Y: np.ndarray
    board: object
    intrinsics_sha256: str | None
    sigma_translation_m: np.ndarray
    sigma_rotation_rad: np.ndarray
    sha256: str
    path: str
    training_images: dict = field(default_factory=dict)
    refined_camera: dict | None = None  # {file, sha256} of the camera model refined with the chain, beside the file

    def camera_file(self, camera_path) -> Path:
        """The camera file that belongs with this chain: when the hand-eye solve refined the intrinsics of
        camera_path (the file it was solved with), the refined model written beside the hand-eye file; else
        camera_path itself. InputError when that refined model is missing or was changed."""
        if self.refined_camera is None or not self.intrinsics_sha256:
            return Path(camera_path)
        given = sha256_file(camera_path) if Path(camera_path).is_file() else None
        if given != self.intrinsics_sha256:
            return Path(camera_path)
        refined = Path(self.path).parent / str(self.refined_camera.get("file", ""))
        if not refined.is_file() or sha256_file(refined) != self.refined_camera.get("sha256"):
            raise InputError(f"this hand-eye solve refined the intrinsics of {camera_path}; its refined model "
                             f"{refined.name} is missing or changed beside it (give it as the intrinsics)", self.path)
        return refined

    def solved_with(self, camera_sha256: str) -> bool:
        """Whether a camera file's sha256 is the intrinsics this chain was solved with, or their refined model."""
        if not self.intrinsics_sha256:
            return True
        refined = (self.refined_camera or {}).get("sha256")
        return camera_sha256 in (self.intrinsics_sha256, refined)


def _transform(data, key, path) -> np.ndarray:
    try:
        T = np.asarray(data.get(key), dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{key} holds malformed numbers", path) from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise InputError(f"{key} must be a 4x4 rigid transform", path)
    if orthonormality_error(T[:3, :3]) > ORTHONORMAL_TOLERANCE:
        raise InputError(f"{key} rotation is not orthonormal", path)
    return T


def read_handeye_file(path) -> HandEyeCalibration:
    """Read and check a handeye.yaml written by `calib handeye`; a missing or garbled file raises InputError."""
    data = load_mapping(path, "hand-eye file")
    setup = data.get("setup")
    if setup not in CHAIN_NAMES:
        raise InputError(f"setup must be one of {', '.join(CHAIN_NAMES)}", path)
    names = CHAIN_NAMES[setup]
    board = data.get("board")
    if not isinstance(board, dict):
        raise InputError("no board recorded (a hand-eye file from --camera-poses cannot be validated with images)",
                         path)
    sigma = data.get("uncertainty_1sigma") or {}
    try:
        sigma_t = np.asarray(sigma.get("translation_mm", [0, 0, 0]), dtype=float) / 1000
        sigma_r = np.radians(np.asarray(sigma.get("rotation_deg", [0, 0, 0]), dtype=float))
    except (TypeError, ValueError, AttributeError):
        raise InputError("uncertainty_1sigma holds malformed numbers", path) from None
    intrinsics = data.get("intrinsics") if isinstance(data.get("intrinsics"), dict) else {}
    inputs = data.get("inputs_sha256") if isinstance(data.get("inputs_sha256"), dict) else {}
    training = inputs.get("images") if isinstance(inputs.get("images"), dict) else {}
    refinement = data.get("intrinsics_refinement") if isinstance(data.get("intrinsics_refinement"), dict) else {}
    refined = refinement.get("refined_camera_file") if isinstance(refinement.get("refined_camera_file"), dict) \
        else None
    return HandEyeCalibration(
        setup, _transform(data, names.x, path), _transform(data, names.y, path), board_from_description(board, path),
        intrinsics.get("sha256"), sigma_t, sigma_r, sha256_file(path), str(path),
        {str(name): str(digest) for name, digest in training.items()}, refined,
    )
