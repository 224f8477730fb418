"""LearnedCues: the cue network (grasp.learning.model.CueNet, exported to ONNX) run by onnxruntime on a frame's
colour and raw depth. Inference needs no PyTorch.

The frame is resized to the network width (320 px by default, aspect kept, multiples of 32), the outputs are
resized back to the frame: the mask is where the mask probability exceeds mask_threshold, the normals are
interpolated and normalised, and the boundary probability is that of the occlusion class.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from calib.errors import InputError
from grasp.depth.cue_inputs import (BOUNDARIES, MASK, NORMALS, network_input, network_size_px, resize_frame,
                                    sigmoid, softmax)
from grasp.depth.cues import Cues
from grasp.depth.frames import RgbdFrame

DEFAULT_MODEL = Path(__file__).resolve().parents[2] / "data" / "models" / "cues.onnx"


def default_model_available() -> bool:
    """Whether the shipped model file is present."""
    return DEFAULT_MODEL.is_file()


def auto_cues_name() -> str:
    """What `auto` cues are, in `grasp complete --cues`, `grasp pick --method` and `grasp locate-tubes`: learned
    when the shipped model is present, else geometric."""
    return "learned" if default_model_available() else "geometric"


@dataclass
class LearnedCues:
    """Cues from the learned network: model_path (.onnx), network width (px), mask threshold, onnxruntime threads,
    whether the network sees the raw depth (use_depth False: colour only), and the weight with which the
    completion keeps the FDC depth inside the mask (Cues.depth_prior_weight; chosen on held-out renders, see
    docs/learned-cues.md)."""

    model_path: Path = DEFAULT_MODEL
    network_width_px: int = 320
    mask_threshold: float = 0.5
    threads: int = 2
    use_depth: bool = False
    depth_prior_weight: float = 30.0
    name: str = "learned"
    _session: object = field(default=None, init=False, repr=False)

    def session(self):
        """The onnxruntime session (created on first use)."""
        if self._session is None:
            path = Path(self.model_path)
            if not path.is_file():
                raise InputError("learned cues not available: no cue model (train one with `grasp train-cues`)", path)
            import onnxruntime as ort

            options = ort.SessionOptions()
            options.intra_op_num_threads = self.threads
            options.inter_op_num_threads = 1
            options.log_severity_level = 3
            try:
                self._session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            except Exception as error:  # onnxruntime raises its own exception types for unreadable models
                raise InputError(f"cannot load the cue model: {str(error).splitlines()[0]}", path) from None
        return self._session

    def raw_outputs(self, rgb: np.ndarray, raw_depth_m: np.ndarray) -> np.ndarray:
        """The network's 7 output channels (7 x h x w at the network resolution) for a frame."""
        size = network_size_px(rgb.shape[1], rgb.shape[0], self.network_width_px)
        small_rgb, small_depth = resize_frame(rgb, raw_depth_m, size)
        x = network_input(small_rgb, small_depth if self.use_depth else None)[None]
        session = self.session()
        return session.run(None, {session.get_inputs()[0].name: x})[0][0]

    def cues_for(self, frame: RgbdFrame) -> Cues:
        """The cues of one frame, at the frame's resolution."""
        output = self.raw_outputs(frame.rgb, frame.raw_depth)
        size = (frame.rgb.shape[1], frame.rgb.shape[0])
        up = cv2.resize(output.transpose(1, 2, 0), size, interpolation=cv2.INTER_LINEAR)
        mask = sigmoid(up[..., MASK][..., 0]) > self.mask_threshold
        boundary = softmax(up[..., BOUNDARIES], axis=-1)[..., 1]
        normals = up[..., NORMALS]
        components = np.moveaxis(normals, -1, 0)  # the length summed over whole planes: as np.linalg.norm, faster
        length = np.sqrt(np.sum(components * components, axis=0))
        normals = normals / np.maximum(length, 1e-6)[..., None]
        return Cues(mask, normals.astype(np.float32), boundary.astype(np.float32), self.name, self.depth_prior_weight)

