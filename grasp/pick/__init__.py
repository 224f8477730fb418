"""The grasp executor: from a camera frame to a tube in the gripper and into its destination slot.

    session = open_session(PickRequest(robot_host, gripper_host, "sim:127.0.0.140", camera_yaml, handeye_yaml))
    record = pick_once(session)      # one JSON-ready record, also appended to the log
    session.close()
"""

from grasp.pick.errors import CAUSES, PickFailed
from grasp.pick.executor import PickRequest, PickSession, open_session, pick_once

__all__ = ["CAUSES", "PickFailed", "PickRequest", "PickSession", "open_session", "pick_once"]
