"""PyBullet backend: the same derived Panda URDF, table, objects, light and cameras, rendered
by TinyRenderer (CPU) in DIRECT mode.

PyBullet's position motors are velocity constraints with a force limit; with the URDF's
efforts they hold the arm against gravity, so no separate compensation is needed.
"""

from __future__ import annotations

import numpy as np

try:
    import pybullet as pb
except ImportError as e:  # pragma: no cover - the dependency is in pyproject.toml
    from srg.sim.base import SimUnavailableError

    raise SimUnavailableError("PyBullet is not installed: pip install pybullet") from e

from srg.geometry import invert_transform, make_transform, quat_to_matrix
from srg.sim.assets import panda_asset_urdf
from srg.sim.base import Frame, check_render_profile
from srg.sim.robot import ARM_JOINTS, FINGER_FORCE, FINGER_JOINTS, panda_urdf_path
from srg.sim.scene import SEG_BACKGROUND, SEG_ROBOT, BoxObject, CompoundObject, SceneSpec, object_parameters

ARM_EFFORT = np.array([87, 87, 87, 87, 12, 12, 12], dtype=float)
POSITION_GAIN = 0.3  # PyBullet's motor gains are per-step error fractions, not N/m
VELOCITY_GAIN = 1.0
SOLVER_ITERATIONS = 100


def _projection_matrix(cam) -> list[float]:
    """TinyRenderer samples pixels at their corners where OpenGL samples their centres, which
    shifts its images by half a pixel against MuJoCo's and against the exposed intrinsics;
    offsetting the principal point by half a pixel in NDC (1/W, 1/H) puts it back (measured
    with the projected corners of the blocks in tests/test_sim_contract.py)."""
    m = list(pb.computeProjectionMatrixFOV(cam.fovy_deg, cam.width / cam.height, cam.near, cam.far))
    m[8] += 1.0 / cam.width  # column-major: row 0, column 2
    m[9] += 1.0 / cam.height  # row 1, column 2
    return m


class PybulletBackend:
    """`render_profile="plain"` loads pybullet_data's URDF with its full-detail visual meshes:
    the baseline `srg bench sim` compares against. The physics is the same either way."""

    name = "pybullet"

    def __init__(self, scene: SceneSpec, render_profile: str = "harness"):
        self.render_profile = check_render_profile(render_profile)
        self.scene = scene
        self.client = pb.connect(pb.DIRECT)
        self._build_world()

    def _build_world(self) -> None:
        """Everything in the world, in a fixed order. Bullet keeps contact caches and solver warm
        starts that neither saveState nor resetting poses clears, so every episode rebuilds the
        world from scratch (~30 ms): episodes are then exactly repeatable."""
        scene, c = self.scene, self.client
        pb.resetSimulation(physicsClientId=c)
        ph = scene.physics
        pb.setTimeStep(ph.timestep, physicsClientId=c)
        pb.setGravity(0, 0, ph.gravity, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, physicsClientId=c)
        urdf = panda_urdf_path() if self.render_profile == "plain" else panda_asset_urdf()
        self.robot = pb.loadURDF(str(urdf), useFixedBase=True,
                                 flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        joint_index, self._link_index = {}, {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            info = pb.getJointInfo(self.robot, j, physicsClientId=c)
            joint_index[info[1].decode()] = j
            self._link_index[info[12].decode()] = j
        self._link_index[pb.getBodyInfo(self.robot, physicsClientId=c)[0].decode()] = -1
        self._arm = [joint_index[n] for n in ARM_JOINTS]
        self._fingers = [joint_index[n] for n in FINGER_JOINTS]
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            pb.changeDynamics(self.robot, j, linearDamping=0, angularDamping=0, physicsClientId=c)

        tx, ty, tz = scene.table_size
        self.table = self._static_box([tx / 2, ty / 2, tz / 2], [*scene.table_centre_xy, -tz / 2], scene.table_rgba)
        self.floor = self._static_box([6, 6, 0.05], [0, 0, scene.floor_z - 0.05], scene.floor_rgba)
        pb.changeDynamics(self.table, -1, lateralFriction=1.0, physicsClientId=c)
        self._objects = {}
        # PyBullet places a body by its centre of mass; an object's frame is this far from it
        # (in the body's frame): zero for a box, the parts' centre of mass for a compound
        self._com = {}
        for o in scene.objects:
            if isinstance(o, BoxObject):
                half = [v / 2 for v in o.size]
                col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
                vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=list(o.rgba),
                                           specularColor=[0.1] * 3, physicsClientId=c)
                uid = pb.createMultiBody(o.mass, col, vis, basePosition=[0, 0, 1], physicsClientId=c)
                self._com[o.name] = np.zeros(3)
            else:
                uid, self._com[o.name] = self._compound_body(o)
            pb.changeDynamics(uid, -1, lateralFriction=o.friction, spinningFriction=0.001,
                              rollingFriction=0.0, physicsClientId=c)
            self._objects[o.name] = uid
        # body uid -> segmentation id
        n_bodies = max([self.robot, self.table, self.floor, *self._objects.values()]) + 2
        self._seg_lut = np.full(n_bodies + 1, SEG_BACKGROUND, dtype=np.int32)  # index uid + 1
        self._seg_lut[self.robot + 1] = SEG_ROBOT
        for name, uid in self._objects.items():
            self._seg_lut[uid + 1] = scene.seg_id(name)
        self._projection = {cam.name: _projection_matrix(cam) for cam in scene.cameras}
        self._sim_time = 0.0

    def _compound_body(self, o: CompoundObject) -> tuple[int, np.ndarray]:
        """One multibody of box and cylinder shapes around the parts' centre of mass (their
        masses by volume, as MuJoCo's geoms are), and that centre in the object's frame."""
        c = self.client
        parts = o.parts
        kind = [pb.GEOM_BOX if p.shape == "box" else pb.GEOM_CYLINDER for p in parts]
        half = [[v / 2 for v in p.size] if p.shape == "box" else [0, 0, 0] for p in parts]
        radii = [p.size[0] if p.shape == "cylinder" else 0 for p in parts]
        lengths = [p.size[1] if p.shape == "cylinder" else 0 for p in parts]
        masses = np.array(o.part_masses())
        com = (masses[:, None] * np.array([p.pos for p in parts])).sum(0) / masses.sum()
        positions = [list(np.asarray(p.pos) - com) for p in parts]
        quats = [list(p.quat) for p in parts]
        col = pb.createCollisionShapeArray(shapeTypes=kind, halfExtents=half, radii=radii, lengths=lengths,
                                           collisionFramePositions=positions,
                                           collisionFrameOrientations=quats, physicsClientId=c)
        vis = pb.createVisualShapeArray(shapeTypes=kind, halfExtents=half, radii=radii, lengths=lengths,
                                        rgbaColors=[list(p.rgba or o.rgba) for p in parts],
                                        visualFramePositions=positions, visualFrameOrientations=quats,
                                        physicsClientId=c)
        uid = pb.createMultiBody(o.mass, col, vis, basePosition=[0, 0, 1], physicsClientId=c)
        return uid, com

    def _static_box(self, half, pos, rgba) -> int:
        c = self.client
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba),
                                   specularColor=[0.1] * 3, physicsClientId=c)
        return pb.createMultiBody(0, col, vis, basePosition=pos, physicsClientId=c)

    # ------------------------------------------------------------------------------ control
    def reset(self, arm_q, finger_width, object_poses) -> None:
        self._build_world()
        c = self.client
        for j, q in zip(self._arm, arm_q):
            pb.resetJointState(self.robot, j, float(q), 0.0, physicsClientId=c)
        for j in self._fingers:
            pb.resetJointState(self.robot, j, finger_width / 2, 0.0, physicsClientId=c)
        for name, (pos, quat) in object_poses.items():
            uid = self._objects[name]
            base = np.asarray(pos) + quat_to_matrix(quat) @ self._com[name]
            pb.resetBasePositionAndOrientation(uid, list(base), list(quat), physicsClientId=c)
            pb.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        self.set_joint_targets(np.asarray(arm_q), finger_width)
        self._sim_time = 0.0

    def set_joint_targets(self, arm_q, finger_width) -> None:
        c = self.client
        pb.setJointMotorControlArray(
            self.robot, self._arm, pb.POSITION_CONTROL, targetPositions=list(arm_q),
            forces=list(ARM_EFFORT), positionGains=[POSITION_GAIN] * 7, velocityGains=[VELOCITY_GAIN] * 7,
            physicsClientId=c)
        pb.setJointMotorControlArray(
            self.robot, self._fingers, pb.POSITION_CONTROL, targetPositions=[finger_width / 2] * 2,
            forces=[FINGER_FORCE] * 2, positionGains=[POSITION_GAIN] * 2, velocityGains=[VELOCITY_GAIN] * 2,
            physicsClientId=c)

    def step(self, n: int) -> None:
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)
        self._sim_time += n * self.scene.physics.timestep

    @property
    def sim_time(self) -> float:
        return self._sim_time

    # ---------------------------------------------------------------------------- queries
    def joint_positions(self) -> np.ndarray:
        states = pb.getJointStates(self.robot, self._arm + self._fingers, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def body_pose(self, name):
        c = self.client
        if name in self._objects:
            pos, quat = pb.getBasePositionAndOrientation(self._objects[name], physicsClientId=c)
            pos = np.asarray(pos) - quat_to_matrix(quat) @ self._com[name]
        else:
            link = self._link_index[name]
            if link == -1:
                pos, quat = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
            else:
                s = pb.getLinkState(self.robot, link, computeForwardKinematics=True, physicsClientId=c)
                pos, quat = s[4], s[5]  # the URDF link frame, not the inertial frame
        return np.array(pos), np.array(quat)

    def body_velocity(self, name):
        c = self.client
        if name in self._objects:
            lin, ang = pb.getBaseVelocity(self._objects[name], physicsClientId=c)
        else:
            s = pb.getLinkState(self.robot, self._link_index[name], computeLinkVelocity=True, physicsClientId=c)
            lin, ang = s[6], s[7]
        return np.array(lin), np.array(ang)

    def _uid_link(self, name):
        if name in self._objects:
            return self._objects[name], -1
        return self.robot, self._link_index[name]

    def in_contact(self, body_a, body_b) -> bool:
        ua, la = self._uid_link(body_a)
        ub, lb = self._uid_link(body_b)
        pts = pb.getContactPoints(bodyA=ua, bodyB=ub, linkIndexA=la, linkIndexB=lb, physicsClientId=self.client)
        return len(pts) > 0

    def is_finite(self) -> bool:
        q = self.joint_positions()
        poses = [self.body_pose(n)[0] for n in self._objects]
        return bool(np.all(np.isfinite(q)) and np.all(np.isfinite(poses)))

    def camera_intrinsics(self, camera):
        return self.scene.camera(camera).intrinsics

    def camera_pose(self, camera) -> np.ndarray:
        cam = self.scene.camera(camera)
        if cam.mount == "world":
            return cam.mount_T_cam.copy()
        pos, quat = self.body_pose(cam.mount)
        return make_transform(pos, quat) @ cam.mount_T_cam

    def physics_parameters(self) -> dict:
        return {
            "engine": "pybullet", "version": pb.getAPIVersion(), "timestep": self.scene.physics.timestep,
            "solver_iterations": SOLVER_ITERATIONS, "gravity": [0, 0, self.scene.physics.gravity],
            "position_gain": POSITION_GAIN, "velocity_gain": VELOCITY_GAIN,
            "arm_effort": ARM_EFFORT.tolist(), "finger_force": FINGER_FORCE, "renderer": "TinyRenderer",
            "render_profile": self.render_profile,
            "objects": {o.name: object_parameters(o) for o in self.scene.objects},
        }

    # -------------------------------------------------------------------------- rendering
    def render(self, camera, depth=True, seg=False) -> Frame:
        cam = self.scene.camera(camera)
        T = self.camera_pose(camera)
        # OpenCV camera axes to OpenGL's: flip y and z; the view matrix is camera-from-world.
        view = (np.diag([1.0, -1.0, -1.0, 1.0]) @ invert_transform(T)).T.reshape(-1).tolist()
        L = self.scene.lighting
        to_light = -np.asarray(L.direction, dtype=float)
        to_light /= np.linalg.norm(to_light)
        flags = 0 if seg else pb.ER_NO_SEGMENTATION_MASK
        _, _, rgba, zbuf, segbuf = pb.getCameraImage(
            cam.width, cam.height, viewMatrix=view, projectionMatrix=self._projection[camera],
            lightDirection=to_light.tolist(), lightColor=[1, 1, 1], lightDistance=2.5,
            shadow=int(L.shadows), lightAmbientCoeff=L.ambient, lightDiffuseCoeff=L.diffuse,
            lightSpecularCoeff=L.specular, renderer=pb.ER_TINY_RENDERER, flags=flags,
            physicsClientId=self.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[..., :3].copy()
        metric = None
        if depth:
            z = np.asarray(zbuf, dtype=np.float64).reshape(cam.height, cam.width)
            n, f = cam.near, cam.far
            metric = (f * n / (f - (f - n) * z)).astype(np.float32)
        segmentation = None
        if seg:
            s = np.asarray(segbuf, dtype=np.int64).reshape(cam.height, cam.width)
            segmentation = self._seg_lut[np.clip(s, -1, len(self._seg_lut) - 2) + 1]
        return Frame(rgb=rgb, depth=metric, seg=segmentation)

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
