"""MuJoCo backend: the Panda compiled from its URDF, the scene added with MjSpec, and an
offscreen EGL renderer that reads colour and depth from one render pass.

MuJoCo's URDF importer gives bodies, joints, inertias and meshes but no actuators, so position
servos (gains after MuJoCo Menagerie's Panda) are added here, and the robot's bodies get
gravity compensation the way a real Panda's torque controller provides it. Collision meshes go
to geom group 3, which the cameras do not draw; the visual meshes are what they see.
"""

from __future__ import annotations

import logging
import os
import re

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede the first `import mujoco`
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import numpy as np

from srg.sim.base import SimUnavailableError

GL_PLATFORMS = ("egl", "osmesa", "glfw")


def check_gl_platform(value: str | None) -> None:
    """MuJoCo renders through the platform MUJOCO_GL names; an unknown one, an empty one, or a
    windowed one without a display is one error that says what to set."""
    if value not in GL_PLATFORMS:
        raise SimUnavailableError(f"MUJOCO_GL={value!r} is not one of {', '.join(GL_PLATFORMS)}; on a machine "
                                  "without a display use MUJOCO_GL=egl (Mesa: apt-get install libegl1 libgl1-mesa-dri)")
    if value == "glfw" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise SimUnavailableError("MUJOCO_GL=glfw opens a window and there is no display (DISPLAY is unset); "
                                  "use MUJOCO_GL=egl")


check_gl_platform(os.environ.get("MUJOCO_GL"))
try:
    import mujoco
except ImportError as e:  # pragma: no cover - the dependency is in pyproject.toml
    raise SimUnavailableError("MuJoCo is not installed: pip install mujoco") from e

from srg.geometry import matrix_to_quat, quat_wxyz_to_xyzw, quat_xyzw_to_wxyz
from srg.sim.assets import panda_asset_urdf
from srg.sim.base import Frame, check_render_profile
from srg.sim.robot import ARM_JOINTS, FINGER_FORCE, FINGER_JOINTS, ROBOT_LINKS, panda_urdf_path
from srg.sim.scene import SEG_BACKGROUND, SEG_ROBOT, BoxObject, SceneSpec, object_parameters

log = logging.getLogger(__name__)
# MuJoCo appends its warnings (an unstable state, say) to MUJOCO_LOG.TXT in the working
# directory unless a handler is set; send them to Python logging instead.
if mujoco.get_mju_user_warning() is None:
    mujoco.set_mju_user_warning(lambda msg: log.warning("MuJoCo: %s", msg))

ARM_KP = np.array([4500, 4500, 3500, 3500, 2000, 2000, 2000], dtype=float)
ARM_KV = np.array([450, 450, 350, 350, 200, 200, 200], dtype=float)
ARM_EFFORT = np.array([87, 87, 87, 87, 12, 12, 12], dtype=float)
FINGER_KP = 1000.0
# MuJoCo's default shadow map (4096 texels over +-2 m, around wherever the light happens to be)
# costs ~40 ms a frame on Mesa. A 256 map over +-0.45 m centred on the workspace has 3.5 mm
# texels: finer than a front-camera pixel on the table (~5 mm), about a wrist-camera pixel at
# grasping height (~3 mm), and as fine as a 1024 map over +-2 m, at a tenth of its cost
# (filtered shadow lookups keep the edges smooth). Shadows beyond that box (behind the robot's
# base) are not drawn.
SHADOW_MAP_SIZE = 256
SHADOW_CLIP = 0.45
SHADOW_CENTRE_XY = (0.5, 0.0)  # middle of the robot's reach on the table
OFFSCREEN_SAMPLES = 0  # no MSAA: TinyRenderer has none either, and it doubles the fill cost
# OpenCV camera axes (x right, y down, z forward) to MuJoCo's (x right, y up, looking along -z).
CV_TO_MJ = np.diag([1.0, -1.0, -1.0])
EGL_HINT = ("MuJoCo could not create an offscreen OpenGL context with MUJOCO_GL={gl}. On Debian "
            "install the EGL loader and Mesa's drivers: apt-get install libegl1 libgl1 "
            "libegl-mesa0 libgl1-mesa-dri (or set MUJOCO_GL=osmesa with libosmesa6).")


def _urdf_for_mujoco(plain: bool) -> str:
    if plain:  # pybullet_data's own URDF and full-detail meshes
        src = panda_urdf_path()
        urdf = src.read_text().replace("package://", f"{src.parent}/")
    else:
        urdf = panda_asset_urdf().read_text()
    extension = ('<mujoco><compiler discardvisual="false" fusestatic="false" '
                 'strippath="false" balanceinertia="true"/></mujoco>')
    robot_tag = re.search(r"<robot\b[^>]*>", urdf)
    return urdf[:robot_tag.end()] + extension + urdf[robot_tag.end():]


class MujocoBackend:
    """`render_profile="plain"` builds the engine's defaults instead of the harness's rendering
    choices (full-detail meshes, a 4096 shadow map, 4x MSAA, every surface casting shadows,
    colour and depth in separate passes through `mujoco.Renderer`): the baseline `srg bench sim`
    compares against. The physics is the same either way."""

    name = "mujoco"

    def __init__(self, scene: SceneSpec, render_profile: str = "harness"):
        self.render_profile = check_render_profile(render_profile)
        self.scene = scene
        spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(render_profile == "plain"))
        self._configure_robot(spec)
        self._add_world(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        # poses are derived quantities: computed now, a fresh backend's cameras and bodies are
        # where the model puts them (as PyBullet's are), not at the origin until the first step
        mujoco.mj_forward(self.model, self.data)
        m = self.model
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
        self._arm_qadr = np.array([m.jnt_qposadr[jid(n)] for n in ARM_JOINTS])
        self._arm_dadr = np.array([m.jnt_dofadr[jid(n)] for n in ARM_JOINTS])
        self._finger_qadr = np.array([m.jnt_qposadr[jid(n)] for n in FINGER_JOINTS])
        self._body_id = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i): i for i in range(m.nbody)}
        self._obj_qadr = {o.name: m.jnt_qposadr[jid(f"{o.name}_free")] for o in scene.objects}
        self._obj_dadr = {o.name: m.jnt_dofadr[jid(f"{o.name}_free")] for o in scene.objects}
        self._cam_id = {c.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c.name) for c in scene.cameras}
        # geom id -> segmentation id
        robot_bodies = {self._body_id[n] for n in ROBOT_LINKS if n in self._body_id}
        self._geom_seg = np.full(m.ngeom, SEG_BACKGROUND, dtype=np.int32)
        for g in range(m.ngeom):
            b = m.geom_bodyid[g]
            if b in robot_bodies:
                self._geom_seg[g] = SEG_ROBOT
        for o in scene.objects:
            b = self._body_id[o.name]
            self._geom_seg[m.body_geomadr[b]:m.body_geomadr[b] + m.body_geomnum[b]] = scene.seg_id(o.name)
        self._renderer = None

    # ----------------------------------------------------------------------------- building
    def _configure_robot(self, spec) -> None:
        colours: dict[tuple, object] = {}
        for geom in spec.geoms:
            if geom.contype == 0 and geom.conaffinity == 0:  # a visual mesh from the URDF
                geom.group = 1
                key = tuple(np.round(geom.rgba, 3))
                if key not in colours:
                    colours[key] = spec.add_material(name=f"robot_{len(colours)}", rgba=geom.rgba,
                                                     specular=0.3, shininess=0.3,
                                                     emission=self.scene.lighting.ambient)
                geom.material = colours[key].name
            else:
                geom.group = 3
                geom.friction = [1.0, 0.01, 0.0001]
                geom.condim = 4
        for body in spec.bodies:
            if body.name != "world":
                body.gravcomp = 1.0
        for joint in spec.joints:
            joint.armature = 0.1
        for i, name in enumerate(ARM_JOINTS):
            act = spec.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=ARM_KP[i], kv=ARM_KV[i])
            act.forcelimited = True
            act.forcerange = [-ARM_EFFORT[i], ARM_EFFORT[i]]
        for name in FINGER_JOINTS:
            act = spec.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=FINGER_KP, kv=20.0)
            act.forcelimited = True
            act.forcerange = [-FINGER_FORCE, FINGER_FORCE]

    def _add_world(self, spec) -> None:
        s = self.scene
        ph = s.physics
        spec.option.timestep = ph.timestep
        spec.option.gravity = [0, 0, ph.gravity]
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0  # stiffer friction: grasped objects do not creep
        spec.stat.extent = 2.0
        spec.stat.center = [0.4, 0.0, 0.2]
        plain = self.render_profile == "plain"
        if not plain:
            spec.visual.quality.shadowsize = SHADOW_MAP_SIZE
            spec.visual.map.shadowclip = SHADOW_CLIP / spec.stat.extent
            spec.visual.quality.offsamples = OFFSCREEN_SAMPLES
        spec.visual.global_.offwidth = max(c.width for c in s.cameras)
        spec.visual.global_.offheight = max(c.height for c in s.cameras)
        spec.visual.map.znear = min(c.near for c in s.cameras) / spec.stat.extent
        spec.visual.map.zfar = max(c.far for c in s.cameras) / spec.stat.extent
        # MuJoCo draws a shadow-casting light in an additive pass that the shadow masks, its
        # ambient term included. The scene's ambient light therefore enters as every material's
        # emission (colour x ambient, unshadowed), which gives the same pixels as a headlight's
        # ambient without the headlight's extra pass.
        spec.visual.headlight.active = 0
        spec.visual.headlight.ambient = [0, 0, 0]
        spec.visual.headlight.diffuse = [0, 0, 0]
        spec.visual.headlight.specular = [0, 0, 0]
        L = s.lighting
        # A directional light's shadow map is an orthographic box of half-width SHADOW_CLIP
        # around the light's axis: aim that axis at the workspace so the box covers it.
        d = np.asarray(L.direction, dtype=float) / np.linalg.norm(L.direction)
        spec.worldbody.add_light(
            name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=list(d),
            pos=list(np.array([*SHADOW_CENTRE_XY, 0.0]) - 2.0 * d), diffuse=[L.diffuse] * 3, ambient=[0, 0, 0],
            specular=[L.specular] * 3, castshadow=L.shadows,
        )
        world = spec.worldbody

        def material(name, rgba):
            return spec.add_material(name=name, rgba=list(rgba), specular=L.specular, shininess=0.2,
                                     emission=L.ambient).name

        world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[6, 6, 0.05],
                       pos=[0, 0, s.floor_z], material=material("floor", s.floor_rgba), castshadow=plain)
        tx, ty, tz = s.table_size
        world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[tx / 2, ty / 2, tz / 2],
                       pos=[*s.table_centre_xy, -tz / 2], material=material("table", s.table_rgba),
                       friction=[1.0, 0.01, 0.0001], castshadow=plain)
        for o in s.objects:
            body = world.add_body(name=o.name, pos=[0, 0, 1.0])
            body.add_freejoint(name=f"{o.name}_free")
            if isinstance(o, BoxObject):
                body.add_geom(name=f"{o.name}_geom", type=mujoco.mjtGeom.mjGEOM_BOX,
                              size=[v / 2 for v in o.size], mass=o.mass, condim=4,
                              friction=[o.friction, 0.01, 0.0001], material=material(o.name, o.rgba))
                continue
            for i, (part, mass) in enumerate(zip(o.parts, o.part_masses())):
                box = part.shape == "box"
                body.add_geom(name=f"{o.name}_geom{i}",
                              type=mujoco.mjtGeom.mjGEOM_BOX if box else mujoco.mjtGeom.mjGEOM_CYLINDER,
                              size=[v / 2 for v in part.size] if box else [part.size[0], part.size[1] / 2, 0],
                              pos=list(part.pos), quat=list(quat_xyzw_to_wxyz(np.asarray(part.quat))), mass=mass,
                              condim=4, friction=[o.friction, 0.01, 0.0001],
                              material=material(f"{o.name}_{i}", part.rgba or o.rgba))
        for c in s.cameras:
            parent = world if c.mount == "world" else spec.body(c.mount)
            R = c.mount_T_cam[:3, :3] @ CV_TO_MJ
            parent.add_camera(name=c.name, pos=list(c.mount_T_cam[:3, 3]),
                              quat=list(quat_xyzw_to_wxyz(matrix_to_quat(R))), fovy=c.fovy_deg)

    # ------------------------------------------------------------------------------ control
    def reset(self, arm_q, finger_width, object_poses) -> None:
        mujoco.mj_resetData(self.model, self.data)
        d = self.data
        d.qpos[self._arm_qadr] = arm_q
        d.qpos[self._finger_qadr] = finger_width / 2
        for name, (pos, quat) in object_poses.items():
            a = self._obj_qadr[name]
            d.qpos[a:a + 3] = pos
            d.qpos[a + 3:a + 7] = quat_xyzw_to_wxyz(quat)
        self.set_joint_targets(np.asarray(arm_q), finger_width)
        mujoco.mj_forward(self.model, d)

    def set_joint_targets(self, arm_q, finger_width) -> None:
        self.data.ctrl[:7] = arm_q
        self.data.ctrl[7:9] = finger_width / 2

    def step(self, n: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    @property
    def sim_time(self) -> float:
        return float(self.data.time)

    # ---------------------------------------------------------------------------- queries
    def joint_positions(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[self._arm_qadr], self.data.qpos[self._finger_qadr]])

    def body_pose(self, name):
        b = self._body_id[name]
        return self.data.xpos[b].copy(), quat_wxyz_to_xyzw(self.data.xquat[b])

    def body_velocity(self, name):
        v = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self._body_id[name], v, 0)
        return v[3:].copy(), v[:3].copy()  # MuJoCo orders (angular, linear)

    def in_contact(self, body_a, body_b) -> bool:
        n = self.data.ncon
        if n == 0:
            return False
        a, b = self._body_id[body_a], self._body_id[body_b]
        g = self.model.geom_bodyid
        b1 = g[self.data.contact.geom1[:n]]
        b2 = g[self.data.contact.geom2[:n]]
        return bool(np.any(((b1 == a) & (b2 == b)) | ((b1 == b) & (b2 == a))))

    def is_finite(self) -> bool:
        # MuJoCo resets the data itself when the state diverges and only counts a warning, so a
        # blown-up episode would otherwise continue from the reset pose.
        w = self.data.warning
        diverged = any(w[k].number > 0 for k in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                                   mujoco.mjtWarning.mjWARN_BADQVEL))
        return not diverged and bool(np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel)))

    def camera_intrinsics(self, camera):
        return self.scene.camera(camera).intrinsics

    def camera_pose(self, camera) -> np.ndarray:
        i = self._cam_id[camera]
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[i].reshape(3, 3) @ CV_TO_MJ
        T[:3, 3] = self.data.cam_xpos[i]
        return T

    def physics_parameters(self) -> dict:
        o = self.model.opt
        return {
            "engine": "mujoco", "version": mujoco.__version__, "timestep": float(o.timestep),
            "integrator": "implicitfast", "cone": "elliptic", "impratio": float(o.impratio),
            "solver_iterations": int(o.iterations), "gravity": o.gravity.tolist(),
            "arm_kp": ARM_KP.tolist(), "arm_kv": ARM_KV.tolist(), "finger_kp": FINGER_KP,
            "finger_force": FINGER_FORCE, "gravity_compensation": True,
            "render_profile": self.render_profile,
            "shadow_map_size": int(self.model.vis.quality.shadowsize),
            "objects": {o.name: object_parameters(o) for o in self.scene.objects},
        }

    # -------------------------------------------------------------------------- rendering
    def render(self, camera, depth=True, seg=False) -> Frame:
        if self.render_profile == "plain":
            return self._render_plain(camera, depth, seg)
        if self._renderer is None:
            self._renderer = _EglRenderer(self.model, self._geom_seg)
        c = self.scene.camera(camera)
        return self._renderer.render(self.data, self._cam_id[camera], c.width, c.height, depth, seg)

    def _render_plain(self, camera, depth, seg) -> Frame:
        c = self.scene.camera(camera)
        if self._renderer is None:
            _load_triton_before_mesa()
            try:
                self._renderer = mujoco.Renderer(self.model, c.height, c.width)
            except Exception as e:
                raise SimUnavailableError(EGL_HINT.format(gl=os.environ.get("MUJOCO_GL"))) from e
        r = self._renderer
        option = mujoco.MjvOption()
        option.geomgroup[:] = [1, 1, 1, 0, 0, 0]
        r.update_scene(self.data, camera=camera, scene_option=option)
        rgb = r.render().copy()
        d = None
        if depth:
            r.enable_depth_rendering()
            d = r.render().copy()
            r.disable_depth_rendering()
        s = None
        if seg:
            r.enable_segmentation_rendering()
            ids = r.render()
            r.disable_segmentation_rendering()
            geom = np.where(ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, ids[..., 0], -1)
            s = np.where(geom >= 0, self._geom_seg[np.clip(geom, 0, None)], SEG_BACKGROUND).astype(np.int32)
        return Frame(rgb=rgb, depth=d, seg=s)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _load_triton_before_mesa() -> None:
    """Triton (installed with torch) bundles its own LLVM. Loaded after Mesa's llvmpipe has
    loaded the system's LLVM, the two clash and the process segfaults the first time torch
    touches triton (creating an AdamW optimiser is enough); loaded first, both work. So any
    process that renders with MuJoCo on Mesa loads triton, if it is installed, before its GL
    context."""
    import importlib.util

    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


def _gl_context(width: int, height: int):
    _load_triton_before_mesa()
    try:
        ctx = mujoco.GLContext(width, height)
        ctx.make_current()
        return ctx
    except Exception as e:  # missing libEGL / Mesa shows up as several exception types
        raise SimUnavailableError(EGL_HINT.format(gl=os.environ.get("MUJOCO_GL"))) from e


class _EglRenderer:
    """One GL context per backend (and so per process); colour and depth in one pass."""

    def __init__(self, model, geom_seg: np.ndarray):
        self.model = model
        self.geom_seg = geom_seg
        w, h = model.vis.global_.offwidth, model.vis.global_.offheight
        self.gl = _gl_context(w, h)
        self.ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.ctx)
        self.ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self.scene = mujoco.MjvScene(model, maxgeom=2000)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = [1, 1, 1, 0, 0, 0]  # group 3 holds the collision meshes
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        extent = model.stat.extent
        near, far = model.vis.map.znear * extent, model.vis.map.zfar * extent
        # reversed-Z depth buffer (ZEROFAR) back to metric depth, as MuJoCo's own Renderer does
        c = -(far + near) / (far - near)
        d = -(2.0 * far * near) / (far - near)
        self._c, self._d = -0.5 * c - 0.5, -0.5 * d

    def render(self, data, cam_id, width, height, want_depth, want_seg) -> Frame:
        self.gl.make_current()
        self.cam.fixedcamid = cam_id
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(rect, self.scene, self.ctx)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        depth_buf = np.empty((height, width), dtype=np.float32) if want_depth else None
        mujoco.mjr_readPixels(rgb, depth_buf, rect, self.ctx)
        rgb = np.ascontiguousarray(rgb[::-1])
        depth = None
        if want_depth:
            depth = np.float32(self._d) / (depth_buf[::-1] + np.float32(self._c))
        seg = self._segmentation(rect, width, height) if want_seg else None
        return Frame(rgb=rgb, depth=depth, seg=seg)

    def _segmentation(self, rect, width, height) -> np.ndarray:
        flags = self.scene.flags
        saved = flags.copy()
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        try:
            mujoco.mjr_render(rect, self.scene, self.ctx)
            buf = np.empty((height, width, 3), dtype=np.uint8)
            mujoco.mjr_readPixels(buf, None, rect, self.ctx)
        finally:
            flags[:] = saved
        segid = buf[::-1].astype(np.int32)
        segid = segid[..., 0] + (segid[..., 1] << 8) + (segid[..., 2] << 16)  # 0: nothing drawn
        lut = np.full(self.scene.ngeom + 1, SEG_BACKGROUND, dtype=np.int32)
        for i in range(self.scene.ngeom):
            g = self.scene.geoms[i]
            if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lut[g.segid + 1] = self.geom_seg[g.objid]
        return lut[np.clip(segid, 0, self.scene.ngeom)]

    def close(self) -> None:
        try:
            self.gl.make_current()
            self.ctx.free()
            self.gl.free()
        except Exception:
            pass
