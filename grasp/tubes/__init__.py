"""From completed depth to grasp points: the tube tops in the camera frame (see grasp.tubes.tops)."""

from grasp.tubes.tops import TubeRefusal, TubeTop, TubeTopOptions, find_tube_tops, grasp_target

__all__ = ["TubeRefusal", "TubeTop", "TubeTopOptions", "find_tube_tops", "grasp_target"]
