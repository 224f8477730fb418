"""The cell's physics in MuJoCo: tubes as free rigid bodies in the racks' holes, the PGI's two fingers on position
actuators with the gripper's force limit, and the arm's links as the motion planner's collision shapes
(grasp.motion.robot_geometry), moved kinematically (mocap bodies) to the flange pose of the current joint angles.

Model, all SI: the table is the plane z = 0; a rack is a floor plate plus one wall bar per row and column boundary,
leaving its square holes as pockets; a tube is a cylinder (plus its cap) of its glass-and-liquid mass; each finger
slides along the hand's y axis (joint value = half the gap between the finger pads) and pushes with at most the
force limit, and a joint equality keeps the two symmetric about the hand, as the PGI's one motor drives both
(independent fingers could shift together sideways, and a tube gripped off its axis would not be centred).
Contact (tuned for < 0.5 mm fingertip penetration and < 0.5 mm slip of a held tube over a lift, see
tests/test_sim_physics.py): 1 ms implicit-fast steps, resting tubes asleep (MuJoCo's island sleeping: a step of
the full rack costs about 15 us instead of 240 us), elliptic friction cones with impratio 10, stiff solref and
solimp close to 1 so that the constraint stays hard, and a small margin (with an equal gap, so that a contact only
pushes once the surfaces meet) so that contacts are found before they do.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from grasp.kinematics.dh import DHParameters, chain_frames
from grasp.motion.robot_geometry import GripperModel, arm_parts
from sim.cell.world import CAP_GAP_M, CAP_SKIRT_M, CAP_TOP_M, RACK_FLOOR_M, Rack, World

TIMESTEP_S = 0.001
SOLREF = "0.002 1"  # time constant (s) and damping ratio of the contact constraint
SOLIMP = "0.99 0.999 0.0005 0.5 2"  # impedance from 0.99 to 0.999 over 0.5 mm of penetration
TUBE_FRICTION, PAD_FRICTION = 0.6, 1.0
FINGER_MASS_KG = 0.1
FINGER_KP_N_M = 20000.0  # position gain: the force limit is reached a few mm short of the target
FINGER_DAMPING_N_S_M = 60.0
HAND_MASS_KG = 20.0  # stands for the arm's stiffness: a tube pushed by the pads gives way, the hand does not
PGI_MAX_FORCE_N = 140.0  # PGI-140-80: 100 % force


def _vec(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _quat(R) -> str:
    """MuJoCo's w x y z quaternion of a rotation matrix."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return _vec((w, x, y, z))


def _mocap_poses(frames):
    """Positions (..., 3) and MuJoCo w x y z quaternions (..., 4) of poses (..., 4, 4)."""
    frames = np.asarray(frames)
    xyzw = Rotation.from_matrix(frames[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(frames.shape[:-2] + (4,))
    return frames[..., :3, 3], xyzw[..., [3, 0, 1, 2]]


def _rack_geoms(rack: Rack) -> list[str]:
    """Floor and wall boxes of a rack, in its frame (origin at the centre of the top face)."""
    size = rack.size_m
    half_x, half_y = size[0] / 2, size[1] / 2
    z_wall = -rack.depth_m / 2
    geoms = [f'<geom type="box" size="{_vec((half_x, half_y, RACK_FLOOR_M / 2))}" '
             f'pos="{_vec((0, 0, -rack.depth_m - RACK_FLOOR_M / 2))}"/>']
    side = rack.hole_side_m / 2

    def bars(count, pitch, half_extent):
        """(centre, half width) of the bars between and around `count` holes along one axis."""
        edges = [-half_extent] + [(i - (count - 1) / 2) * pitch + s for i in range(count) for s in (-side, side)]
        edges.append(half_extent)
        return [((a + b) / 2, (b - a) / 2) for a, b in zip(edges[::2], edges[1::2])]

    for y, half in bars(rack.rows, rack.pitch_m, half_y):
        geoms.append(f'<geom type="box" size="{_vec((half_x, half, rack.depth_m / 2))}" pos="{_vec((0, y, z_wall))}"/>')
    for x, half in bars(rack.cols, rack.pitch_m, half_x):
        geoms.append(f'<geom type="box" size="{_vec((half, half_y, rack.depth_m / 2))}" pos="{_vec((x, 0, z_wall))}"/>')
    return geoms


def _tube_body(tube, T_base_tube) -> str:
    """A free body for the tube: the glass cylinder and, when capped, the cap (its origin at the tube's bottom)."""
    r, length = tube.outer_radius_m, tube.length_m
    geoms = [f'<geom name="{tube.id}" type="cylinder" size="{_vec((r, length / 2))}" pos="{_vec((0, 0, length / 2))}" '
             f'mass="{tube.mass_kg:.6g}" friction="{TUBE_FRICTION} 0.005 0.0001"/>']
    if tube.capped:
        half = (CAP_SKIRT_M + CAP_TOP_M) / 2
        geoms.append(f'<geom name="{tube.id}_cap" type="cylinder" size="{_vec((r + CAP_GAP_M, half))}" '
                     f'pos="{_vec((0, 0, length - CAP_SKIRT_M + half))}" mass="0.002"/>')
    position = T_base_tube[:3, 3] + T_base_tube[:3, 2] * 0.0002
    return (f'<body name="tube_{tube.id}" pos="{_vec(position)}" quat="{_quat(T_base_tube[:3, :3])}">'
            f'<freejoint/>{"".join(geoms)}</body>')


def _arm_bodies(dh: DHParameters, gripper: GripperModel) -> str:
    """Mocap bodies for DH frames 0..5 carrying the arm's capsules; the hand (gripper body and fingers) is a free
    body welded to a mocap target at the flange, so that it moves with a real velocity (a teleported mocap body has
    none, and friction could not lift a tube)."""
    parts = arm_parts(dh)
    bodies = []
    for link in range(6):
        geoms = []
        for part in (p for p in parts if p.link == link):
            T = part.shape.T_frame_shape
            radius, length = part.shape.dims
            geoms.append(f'<geom type="capsule" size="{_vec((radius, length / 2))}" pos="{_vec(T[:3, 3])}" '
                         f'quat="{_quat(T[:3, :3])}"/>')
        bodies.append(f'<body name="link{link}" mocap="true">{"".join(geoms)}</body>')
    bx, by, bz = gripper.body_size_m
    fx, fy, fz = gripper.finger_size_m
    finger_z = bz + fz / 2
    fingers = []
    for name, sign in (("left", 1), ("right", -1)):
        fingers.append(
            f'<body name="finger_{name}"><joint name="{name}" type="slide" axis="0 {sign} 0" '
            f'range="0 {gripper.opening_m / 2:.6g}" damping="{FINGER_DAMPING_N_S_M}" armature="0.01"/>'
            f'<geom name="pad_{name}" type="box" size="{_vec((fx / 2, fy / 2, fz / 2))}" '
            f'pos="{_vec((0, sign * fy / 2, finger_z))}" mass="{FINGER_MASS_KG}" '
            f'friction="{PAD_FRICTION} 0.005 0.0001"/></body>')
    bodies.append('<body name="hand_target" mocap="true"/>')
    bodies.append(f'<body name="hand" gravcomp="1"><freejoint/><geom type="box" size="{_vec((bx / 2, by / 2, bz / 2))}" '
                  f'pos="{_vec((0, 0, bz / 2))}" mass="{HAND_MASS_KG}"/>{"".join(fingers)}</body>')
    return "".join(bodies)


def cell_mjcf(world: World, dh: DHParameters, gripper: GripperModel) -> str:
    """The MJCF text of the world: table, racks, tubes in their start holes, arm and gripper."""
    racks = [f'<body name="rack_{rack.name}" pos="{_vec(rack.T_base_rack[:3, 3])}" '
             f'quat="{_quat(rack.T_base_rack[:3, :3])}">{"".join(_rack_geoms(rack))}</body>' for rack in world.racks]
    tubes = [_tube_body(tube, world.start_pose(tube)) for tube in world.tubes]
    actuators = [f'<position name="{name}" joint="{name}" kp="{FINGER_KP_N_M}" ctrlrange="0 {gripper.opening_m / 2}" '
                 f'forcerange="-{PGI_MAX_FORCE_N} {PGI_MAX_FORCE_N}"/>' for name in ("left", "right")]
    return f"""<mujoco model="cell">
  <option timestep="{TIMESTEP_S}" integrator="implicitfast" cone="elliptic" impratio="10">
    <flag sleep="enable"/>
  </option>
  <default><geom solref="{SOLREF}" solimp="{SOLIMP}" condim="4"/></default>
  <worldbody>
    <geom name="table" type="plane" size="2 2 0.01"/>
    {"".join(racks)}
    {"".join(tubes)}
    {_arm_bodies(dh, gripper)}
  </worldbody>
  <contact><exclude body1="finger_left" body2="finger_right"/><exclude body1="hand" body2="link5"/>
    <exclude body1="hand" body2="link4"/></contact>
  <equality><weld body1="hand" body2="hand_target" solref="{SOLREF}"/>
    <joint joint1="left" joint2="right" solref="{SOLREF}"/></equality>
  <actuator>{"".join(actuators)}</actuator>
</mujoco>"""


@dataclass(frozen=True)
class FingerContacts:
    """What the fingers feel: the tube ids touching the left and right pads, the deepest pad penetration (m)."""

    left: frozenset
    right: frozenset
    penetration_m: float

    @property
    def held(self) -> str | None:
        """The tube both pads touch, if exactly one does."""
        both = self.left & self.right
        return next(iter(both)) if len(both) == 1 else None


class CellPhysics:
    """The MuJoCo model of one world and its stepping; no threads, no network (PhysicsWorld adds those)."""

    def __init__(self, world: World, dh: DHParameters, gripper: GripperModel | None = None):
        self.world, self.dh = world, dh
        self.gripper = gripper or GripperModel()
        self.model = mujoco.MjModel.from_xml_string(cell_mjcf(world, dh, self.gripper))
        self.data = mujoco.MjData(self.model)
        self.tube_ids = [tube.id for tube in world.tubes]
        body = lambda name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        self.tube_bodies = np.array([body(f"tube_{i}") for i in self.tube_ids], dtype=int)
        self.mocap_hand = int(self.model.body_mocapid[body("hand_target")])
        self.mocap_order = np.array([self.model.body_mocapid[body(f"link{k}")] for k in range(6)] + [self.mocap_hand])
        self.hand_body = body("hand")
        hand_joint = self.model.body_jntadr[self.hand_body]
        self.hand_qpos, self.hand_dof = int(self.model.jnt_qposadr[hand_joint]), int(self.model.jnt_dofadr[hand_joint])
        geom = lambda name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
        self.pads = (geom("pad_left"), geom("pad_right"))
        self.tube_lengths = np.array([t.length_m for t in world.tubes])
        self.tube_radii = np.array([t.outer_radius_m for t in world.tubes])
        self.tube_capped = np.array([t.capped for t in world.tubes], dtype=bool)
        self.tube_of_geom = {geom(i): i for i in self.tube_ids}
        self.tube_of_geom.update({geom(f"{t.id}_cap"): t.id for t in world.tubes if t.capped})
        self.finger_qpos = [int(self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)])
                            for n in ("left", "right")]
        self.set_fingers(self.gripper.opening_m, PGI_MAX_FORCE_N)
        for index in self.finger_qpos:
            self.data.qpos[index] = self.gripper.opening_m / 2
        mujoco.mj_forward(self.model, self.data)

    def set_arm(self, q, teleport: bool = False) -> None:
        """Put the arm's links and the hand's target at joint angles q (6, rad); with teleport the hand itself
        jumps there too (at start and after a reset; otherwise the weld pulls it along)."""
        frames = chain_frames(self.dh, np.asarray(q, dtype=float))
        self._place(frames)
        if teleport:
            self.set_hand(frames[6], teleport=True)

    def _place(self, frames) -> None:
        """Move the mocap bodies of DH frames 0..6 (frames: (..., 7, 4, 4)); several sets of frames are
        placed one after the other, for consecutive steps, by `step`."""
        positions, quaternions = _mocap_poses(frames)
        self.data.mocap_pos[self.mocap_order] = positions
        self.data.mocap_quat[self.mocap_order] = quaternions

    def _set_mocap(self, mocap: int, T) -> None:
        positions, quaternions = _mocap_poses(np.asarray(T)[None])
        self.data.mocap_pos[mocap], self.data.mocap_quat[mocap] = positions[0], quaternions[0]

    def set_hand(self, T_base_flange, teleport: bool = False) -> None:
        """Move only the hand's target to a flange pose (4x4, m), for tests of the fingers without an arm; with
        teleport the hand itself jumps there, at rest."""
        T = np.asarray(T_base_flange, dtype=float)
        self._set_mocap(self.mocap_hand, T)
        if teleport:
            self.data.qpos[self.hand_qpos:self.hand_qpos + 3] = T[:3, 3]
            self.data.qpos[self.hand_qpos + 3:self.hand_qpos + 7] = self.data.mocap_quat[self.mocap_hand]
            self.data.qvel[self.hand_dof:self.hand_dof + 6] = 0.0
            mujoco.mj_forward(self.model, self.data)

    def set_fingers(self, gap_m: float, force_n: float) -> None:
        """Drive the fingers toward a gap between the pads (m), pushing with at most force_n (N)."""
        half = float(np.clip(gap_m / 2, 0.0, self.gripper.opening_m / 2))
        self.data.ctrl[:2] = half
        self.model.actuator_forcerange[:2] = [-force_n, force_n]

    def finger_gap_m(self) -> float:
        """The gap between the pads now (m)."""
        return float(sum(self.data.qpos[i] for i in self.finger_qpos))

    def step(self, count: int = 1, q_from=None, q_to=None) -> None:
        """Advance count steps of TIMESTEP_S; with q_from and q_to the arm moves linearly in joint space from one
        to the other over the steps."""
        poses = None
        if q_from is not None and q_to is not None:
            fractions = np.arange(1, count + 1)[:, None] / count
            frames = chain_frames(self.dh, np.asarray(q_from) + fractions * (np.asarray(q_to) - np.asarray(q_from)))
            poses = _mocap_poses(frames)
        for k in range(count):
            if poses is not None:
                self.data.mocap_pos[self.mocap_order] = poses[0][k]
                self.data.mocap_quat[self.mocap_order] = poses[1][k]
            mujoco.mj_step(self.model, self.data)

    def place_tube(self, tube_id: str, T_base_tube) -> None:
        """Put a tube at rest at a pose (4x4, m; origin at its bottom centre)."""
        joint = self.model.body_jntadr[self.tube_bodies[self.tube_ids.index(tube_id)]]
        qpos, dof = self.model.jnt_qposadr[joint], self.model.jnt_dofadr[joint]
        x, y, z, w = Rotation.from_matrix(np.asarray(T_base_tube)[:3, :3]).as_quat()
        self.data.qpos[qpos:qpos + 7] = [*np.asarray(T_base_tube)[:3, 3], w, x, y, z]
        self.data.qvel[dof:dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def tube_poses(self) -> list:
        """(TubeSpec, T_base_tube) of every tube now."""
        T = np.tile(np.eye(4), (len(self.tube_ids), 1, 1))
        T[:, :3, :3] = self.data.xmat[self.tube_bodies].reshape(-1, 3, 3)
        T[:, :3, 3] = self.data.xpos[self.tube_bodies]
        return list(zip(self.world.tubes, T))

    def finger_contacts(self) -> FingerContacts:
        """The tubes touching each pad and the deepest pad-tube penetration (m, 0 when none)."""
        ncon = self.data.ncon
        geoms, dist = self.data.contact.geom[:ncon], self.data.contact.dist[:ncon]
        touching, deepest = [], 0.0
        for pad in self.pads:
            other = np.where(geoms[:, 0] == pad, geoms[:, 1], np.where(geoms[:, 1] == pad, geoms[:, 0], -1))
            found = {self.tube_of_geom[g] for g, d in zip(other, dist) if g in self.tube_of_geom and d < 0.0}
            touching.append(frozenset(found))
            hits = [-d for g, d in zip(other, dist) if g in self.tube_of_geom and d < 0.0]
            deepest = max([deepest, *hits])
        return FingerContacts(touching[0], touching[1], float(deepest))

    def hand_pose(self) -> np.ndarray:
        """The hand's pose now (T_base_flange of the gripper body, 4x4)."""
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.hand_body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.hand_body]
        return T

    def tube_between_pads(self) -> float | None:
        """The width (m) of the tube whose axis passes between the finger pads (within their height and depth,
        inside the current gap), the most central one if several; None when there is none. Where the pads reach
        a cap, the cap's width."""
        T_hand_base = np.linalg.inv(self.hand_pose())
        _, _, body_z = self.gripper.body_size_m
        pad_x, _, pad_z = self.gripper.finger_size_m
        middle = body_z + pad_z / 2
        R = T_hand_base[:3, :3] @ self.data.xmat[self.tube_bodies].reshape(-1, 3, 3)
        start = self.data.xpos[self.tube_bodies] @ T_hand_base[:3, :3].T + T_hand_base[:3, 3]
        axis = R[:, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            along = np.where(np.abs(axis[:, 2]) > 1e-6, (middle - start[:, 2]) / axis[:, 2], 0.0)
        along = np.clip(along, 0.0, self.tube_lengths)
        point = start + along[:, None] * axis
        radius = self.tube_radii + np.where(self.tube_capped & (along > self.tube_lengths - CAP_SKIRT_M), CAP_GAP_M, 0.0)
        inside = ((np.abs(point[:, 2] - middle) <= pad_z / 2) & (np.abs(point[:, 0]) <= pad_x / 2 + radius)
                  & (np.abs(point[:, 1]) + radius <= self.finger_gap_m() / 2 + 0.0005))
        if not inside.any():
            return None
        candidates = np.flatnonzero(inside)
        return float(2 * radius[candidates[np.argmin(np.abs(point[candidates, 1]))]])
