"""From a captured frame to tube tops in the base frame: depth completion by the chosen method, the tube-top
finder, and the mapping to the base with uncertainty.

Methods (`--method`): raw (the sensor depth as it is), fdc (FDC alone), geometric (FDC + global optimisation with
cues estimated from the frame), learned (the same with the learned cues of grasp.depth.learned_cues), oracle (the
same with the simulated cell's ground-truth cues: the upper bound, only in simulation).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from calib.errors import InputError
from grasp.depth.camera import Intrinsics
from grasp.depth.cues import GeometricCues, OracleCues
from grasp.depth.evaluate import Method
from grasp.depth.frames import GroundTruth, RgbdFrame
from grasp.depth.learned_cues import auto_cues_name
from grasp.depth.method_names import PICK_METHODS  # noqa: F401 - the names, kept light for the command line
from grasp.depth.pipeline import CompletionOptions
from grasp.pick.errors import PickFailed
from grasp.pick.mapping import DetectedTube, tops_in_base
from grasp.tubes.locate import completed_with_cues
from grasp.tubes.rack import RackDescription, RackPose
from grasp.tubes.tops import TubeRefusal, TubeTopOptions, find_tube_tops



def learned_cues():
    """The learned cues provider, imported only when asked for; InputError when it is not installed."""
    try:
        from grasp.depth.learned_cues import LearnedCues
    except ImportError:
        raise InputError("learned cues not available: grasp.depth.learned_cues is not installed in this version "
                         "(use --method geometric, fdc, raw or oracle)") from None
    return LearnedCues()


def completion_method(name: str, options: CompletionOptions = CompletionOptions()) -> Method:
    """The completion of a method name (one of PICK_METHODS, or auto: learned when the shipped cue model is
    present, else geometric, as `grasp complete` chooses its cues)."""
    if name == "auto":
        name = auto_cues_name()
    if name == "raw":
        return Method("raw", "raw sensor depth", None, None)
    if name == "fdc":
        return Method("fdc", "FDC", None, options)
    if name == "geometric":
        return Method("geometric", "FDC + geometric cues", GeometricCues(), options)
    if name == "oracle":
        return Method("oracle", "FDC + oracle cues", OracleCues(), options)
    if name == "learned":
        return Method("learned", "FDC + learned cues", learned_cues(), options)
    raise InputError(f"--method must be auto or one of {', '.join(PICK_METHODS)}, got {name!r}")


@dataclass(frozen=True)
class Perception:
    """What one frame gave: the completed depth (m), the trustworthy tubes in the base frame (the targets), the
    stage times (s), the tubes seen standing but not trustworthy enough to pick (silhouettes whose height the
    view leaves uncertain; obstacles only), and the method's cues of the frame (None for a method without)."""

    depth_m: np.ndarray
    tubes: list
    completion_s: float
    tops_s: float
    uncertain: list = field(default_factory=list)
    cues: object = None

    @property
    def obstacles(self) -> list:
        """Every tube seen, trustworthy or not: what the collision scene must hold."""
        return self.tubes + self.uncertain


def perceive(method: Method, rgb, raw_depth, intrinsics: Intrinsics, T_base_ee, T_ee_cam, sigma_translation_m,
             sigma_rotation_rad, truth: GroundTruth | None = None,
             tube_options: TubeTopOptions = TubeTopOptions(), rack: RackDescription | None = None,
             T_base_rack: np.ndarray | None = None) -> Perception:
    """Complete the depth (values below the trusted range dropped), find the tube tops (over the holes of the
    source rack when its description is given: placed by its layout pose T_base_rack through the calibrated chain
    when that is given too, else searched for in the depth; with a method's cues, also from the glass's
    silhouettes) and map the trustworthy ones (confidence >= the finder's minimum) to the base frame.
    PickFailed(not_detected) when the finder refuses or finds nothing trustworthy."""
    clock = time.perf_counter()
    depth, cues = complete_frame(method, rgb, raw_depth, intrinsics, truth)
    completion_s = time.perf_counter() - clock
    clock = time.perf_counter()
    pose = None
    if rack is not None and T_base_rack is not None:
        T_cam_base = np.linalg.inv(np.asarray(T_base_ee) @ np.asarray(T_ee_cam))
        pose = RackPose(T_cam_base @ np.asarray(T_base_rack), rack, 0)
    try:
        tops = find_tube_tops(depth, intrinsics, tube_options, rack, cues=cues, rack_pose=pose)
    except TubeRefusal as exc:
        raise PickFailed("not_detected", f"no tube found ({method.name} depth): {exc}") from None
    # Untrustworthy silhouettes still show a tube standing in its hole: obstacles, not targets.
    kept = [t for t in tops if t.confidence >= tube_options.min_confidence or t.height_sigma_m is not None]
    tops_s = time.perf_counter() - clock
    seen = tops_in_base(kept, T_base_ee, T_ee_cam, intrinsics, sigma_translation_m, sigma_rotation_rad)
    tubes = [t for t in seen if t.confidence >= tube_options.min_confidence]
    if not tubes:
        raise PickFailed("not_detected", f"no tube found ({method.name} depth): no trustworthy tube top")
    return Perception(depth, tubes, completion_s, tops_s,
                      [t for t in seen if t.confidence < tube_options.min_confidence], cues)


def complete_frame(method: Method, rgb, raw_depth, intrinsics: Intrinsics, truth: GroundTruth | None = None):
    """The completed depth of a capture (m; values below the trusted range dropped to 0) and the method's cues
    (None for a method without)."""
    return completed_with_cues(method, RgbdFrame("capture", rgb, np.asarray(raw_depth, dtype=np.float32),
                                                 intrinsics, truth))


def nearest_first(tubes: list[DetectedTube], point_xy) -> list[DetectedTube]:
    """The tubes ordered by horizontal distance (m) of their tops from point_xy."""
    return sorted(tubes, key=lambda t: float(np.hypot(*(t.top_base_m[:2] - np.asarray(point_xy)))))
