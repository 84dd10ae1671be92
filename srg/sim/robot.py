"""The Franka Panda, as both simulators load it, and the one shared controller.

The kinematic chain is read from `pybullet_data/franka_panda/panda.urdf` itself, so the
controller, MuJoCo and PyBullet agree on the robot by construction. The controller turns an
absolute tool-centre-point (TCP) pose target into joint targets with damped least-squares
inverse kinematics; both backends then track those joint targets with their own position
servos. Nothing here imports a physics engine.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from srg.geometry import axis_angle_matrix, make_transform, quat_to_matrix, rotation_error, rpy_to_matrix

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
FINGER_LINKS = ("panda_leftfinger", "panda_rightfinger")
HAND_LINK = "panda_hand"
ROBOT_LINKS = tuple(f"panda_link{i}" for i in range(9)) + (HAND_LINK,) + FINGER_LINKS
TCP_LINK = "panda_grasptarget"  # between the finger pads, 0.105 m along the hand's z axis

# A comfortable top-down posture above the table; the IK's null space pulls toward it so that
# the elbow does not drift over long episodes.
HOME_Q = np.array([0.0, -0.35, 0.0, -2.25, 0.0, 1.9, 0.785])
MAX_FINGER_WIDTH = 0.08  # both fingers open, metres
FINGER_FORCE = 20.0  # N per finger, the URDF's effort limit
# Joint targets move at most this fast: the Panda's rated joint speeds (URDF velocity limits).
ARM_MAX_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
FINGER_MAX_SPEED = 0.1  # m/s per finger, like the Franka Hand


def panda_urdf_path() -> Path:
    import pybullet_data  # data only: the package ships the URDF and meshes, no engine code

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    kind: str  # revolute | prismatic | fixed
    origin: np.ndarray  # 4x4 parent-from-joint at q = 0
    axis: np.ndarray
    lower: float
    upper: float


def parse_urdf_joints(urdf_path: Path) -> dict[str, Joint]:
    joints = {}
    for j in ET.parse(urdf_path).getroot().iter("joint"):
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        a = j.find("axis")
        axis = np.array([float(v) for v in (a.get("xyz") if a is not None else "1 0 0").split()])
        lim = j.find("limit")
        lower = float(lim.get("lower", 0)) if lim is not None else 0.0
        upper = float(lim.get("upper", 0)) if lim is not None else 0.0
        joints[j.get("name")] = Joint(
            name=j.get("name"), parent=j.find("parent").get("link"), child=j.find("child").get("link"),
            kind=j.get("type"), origin=make_transform(xyz, rpy_to_matrix(*rpy)), axis=axis,
            lower=lower, upper=upper,
        )
    return joints


class PandaKinematics:
    """Forward kinematics and the geometric Jacobian of the arm, from the URDF."""

    def __init__(self, urdf_path: Path | None = None):
        joints = parse_urdf_joints(urdf_path or panda_urdf_path())
        by_child = {j.child: j for j in joints.values()}
        chain, link = [], TCP_LINK
        while link in by_child:  # walk from the TCP back to the base
            chain.append(by_child[link])
            link = by_child[link].parent
        self.chain = chain[::-1]
        self.arm = [j for j in self.chain if j.kind == "revolute"]
        assert [j.name for j in self.arm] == list(ARM_JOINTS), "unexpected Panda URDF chain"
        self.lower = np.array([j.lower for j in self.arm])
        self.upper = np.array([j.upper for j in self.arm])
        # The hand-from-TCP offset, so that callers can move between the two frames.
        self.hand_T_tcp = np.eye(4)
        for j in self.chain[self.chain.index(by_child[HAND_LINK]) + 1:]:
            self.hand_T_tcp = self.hand_T_tcp @ j.origin

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World-from-TCP transform, and each arm joint's world axis and origin."""
        T = np.eye(4)
        axes, origins = [], []
        i = 0
        for j in self.chain:
            T = T @ j.origin
            if j.kind == "revolute":
                axes.append(T[:3, :3] @ j.axis)
                origins.append(T[:3, 3].copy())
                T = T @ make_transform(np.zeros(3), axis_angle_matrix(j.axis, q[i]))
                i += 1
        return T, np.array(axes), np.array(origins)

    def tcp_pose(self, q: np.ndarray) -> np.ndarray:
        return self.forward(q)[0]

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T, axes, origins = self.forward(q)
        J = np.zeros((6, 7))
        J[:3] = np.cross(axes, T[:3, 3] - origins).T
        J[3:] = axes.T
        return J, T


@lru_cache(maxsize=1)
def panda_kinematics() -> PandaKinematics:
    return PandaKinematics()


class PoseController:
    """Absolute TCP pose target -> arm joint targets, shared by every backend.

    Damped least squares with a null-space pull toward `HOME_Q`, warm-started from the previous
    solution. The result is rate-limited to the Panda's joint speeds over one control period, so
    an unreachable or far target (a random action, a bad policy output) moves the arm toward it
    smoothly instead of slamming the servos.
    """

    def __init__(self, control_dt: float, damping: float = 0.05, max_iters: int = 40):
        self.kin = panda_kinematics()
        self.control_dt = control_dt
        self.damping = damping
        self.max_iters = max_iters

    def solve_ik(self, pos, quat, q_seed) -> np.ndarray:
        R_target = quat_to_matrix(quat)
        q = np.clip(np.array(q_seed, dtype=np.float64), self.kin.lower, self.kin.upper)
        lam2 = self.damping ** 2
        for _ in range(self.max_iters):
            J, T = self.kin.jacobian(q)
            err = np.concatenate([np.asarray(pos) - T[:3, 3], rotation_error(R_target, T[:3, :3])])
            if np.linalg.norm(err[:3]) < 2e-4 and np.linalg.norm(err[3:]) < 2e-3:
                break
            JJt = J @ J.T + lam2 * np.eye(6)
            dq = J.T @ np.linalg.solve(JJt, err)
            J_pinv = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(6))
            dq += (np.eye(7) - J_pinv @ J) @ (0.1 * (HOME_Q - q))
            step = np.max(np.abs(dq))
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, self.kin.lower, self.kin.upper)
        return q

    def joint_targets(self, pos, quat, q_previous_target) -> np.ndarray:
        q = self.solve_ik(pos, quat, q_previous_target)
        max_step = ARM_MAX_VELOCITY * self.control_dt
        return q_previous_target + np.clip(q - q_previous_target, -max_step, max_step)


def top_down_quat(yaw: float) -> np.ndarray:
    """TCP orientation pointing straight down, with the fingers closing along (cos yaw, sin yaw)."""
    from srg.geometry import matrix_to_quat

    closing = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(closing, z)  # so that y = z x x = closing
    return matrix_to_quat(np.stack([x, closing, z], axis=1))
