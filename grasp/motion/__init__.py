"""Motion for the tube cell: collision model (coal), RRT-Connect with shortcutting, checked cubic B-splines,
TOPP-RA timing (toppra) sampled as a servoJ stream, Cartesian lines and the grasp motion; scenes from YAML.

Typical use:

    scene = default_scene()
    arm = URKinematics(T_flange_tcp=scene.gripper.T_flange_tcp())
    planner = make_planner(scene, arm)
    plan = plan_to_pose(planner, arm, q_start, T_base_tcp)
    stream = plan.trajectory.samples(planner.motion_limits.rate_hz)   # rows [t, q1..q6]
"""

from grasp.motion.cell import cell_checker
from grasp.motion.collision import CollisionChecker, LinearPath
from grasp.motion.grasp_motion import GraspOptions, GraspPlan, plan_grasp
from grasp.motion.planner import JointPlanner, MotionPlan, PlanOptions
from grasp.motion.pose_planning import free_goals, make_planner, plan_to_pose
from grasp.motion.scene import Scene, Tube, default_scene, load_scene
from grasp.motion.spline import CENTRIPETAL, CHORD_LENGTH, JointSpline
from grasp.motion.timing import MotionLimits, Trajectory, stop_and_go_duration, time_optimal

__all__ = ["cell_checker", "CollisionChecker", "LinearPath", "GraspOptions", "GraspPlan", "plan_grasp",
           "JointPlanner", "MotionPlan", "PlanOptions", "free_goals", "make_planner", "plan_to_pose", "Scene", "Tube",
           "default_scene", "load_scene", "CENTRIPETAL", "CHORD_LENGTH", "JointSpline", "MotionLimits", "Trajectory",
           "stop_and_go_duration", "time_optimal"]
