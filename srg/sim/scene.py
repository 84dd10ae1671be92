"""Engine-agnostic description of the world: table, objects, light, cameras, physics.

A task fills a `SceneSpec`; each backend builds exactly this scene in its engine. Everything
that must agree between MuJoCo and PyBullet (sizes, masses, frictions, the light, the cameras'
intrinsics and extrinsics, the time step) is a number here, so the two cannot drift apart.

Frames: the world frame is the robot base frame, with the table top at z = 0. Camera poses are
world-from-camera (or mount-link-from-camera) transforms with OpenCV axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from srg.geometry import look_at

SEG_BACKGROUND = 0  # table, floor, sky
SEG_ROBOT = 1
FIRST_OBJECT_SEG_ID = 2  # objects get FIRST_OBJECT_SEG_ID + their index in SceneSpec.objects


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels, pixel centres at integer coordinates (OpenCV)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


@dataclass(frozen=True)
class CameraSpec:
    name: str
    width: int
    height: int
    fovy_deg: float  # vertical field of view; square pixels
    mount: str  # "world" or the robot link the camera is fixed to
    mount_T_cam: np.ndarray = field(repr=False)  # 4x4, OpenCV axes
    near: float = 0.02
    far: float = 4.0

    @property
    def intrinsics(self) -> Intrinsics:
        # OpenGL rasterises pixel (i, j) at its centre (i + 0.5, j + 0.5); shifting by half a
        # pixel gives OpenCV's integer-centre convention, hence (W - 1) / 2.
        f = 0.5 * self.height / np.tan(np.radians(self.fovy_deg) / 2)
        return Intrinsics(f, f, (self.width - 1) / 2, (self.height - 1) / 2, self.width, self.height)


def default_cameras(width: int, height: int) -> tuple[CameraSpec, CameraSpec]:
    """The `front` camera (fixed, facing the robot across the table, from above) and the
    `wrist` camera (on the hand, beside the fingers, looking past the finger tips)."""
    front = CameraSpec(
        name="front", width=width, height=height, fovy_deg=45.0, mount="world",
        mount_T_cam=look_at(eye=(1.08, 0.0, 0.60), target=(0.50, 0.0, 0.05)), near=0.05, far=10.0,
    )
    # In the hand frame z points along the fingers and y along the closing axis; the camera
    # sits 7 cm to the side of the fingers and looks 20 cm beyond the finger tips.
    wrist = CameraSpec(
        name="wrist", width=width, height=height, fovy_deg=75.0, mount="panda_hand",
        mount_T_cam=look_at(eye=(0.07, 0.0, 0.02), target=(0.0, 0.0, 0.30), up=(1.0, 0.0, 0.0)),
        near=0.01, far=3.0,
    )
    return front, wrist


@dataclass(frozen=True)
class BoxObject:
    name: str
    size: tuple[float, float, float]  # full extents, metres
    mass: float  # kg
    friction: float  # Coulomb coefficient against the table and the fingers
    rgba: tuple[float, float, float, float]

    @property
    def rest_height(self) -> float:
        """Height of the object's origin above the table when it stands upright on it."""
        return self.size[2] / 2

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) corner of the bounding box, in the object's frame."""
        half = np.asarray(self.size, float) / 2
        return -half, half


PART_SHAPES = ("box", "cylinder")
# PyBullet's shape arrays (createVisualShapeArray) crash the process beyond 16 shapes, so a
# compound that both engines load has at most this many parts.
MAX_COMPOUND_PARTS = 16


@dataclass(frozen=True)
class Part:
    """One primitive of a compound object, in the object's frame. A cylinder's axis is the
    part's z axis."""

    shape: str  # "box" | "cylinder"
    size: tuple[float, ...]  # box: full extents (x, y, z); cylinder: (radius, height)
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)  # x, y, z, w
    rgba: tuple[float, float, float, float] | None = None  # the object's colour when None

    def __post_init__(self):
        if self.shape not in PART_SHAPES:
            raise ValueError(f"part shape must be one of {', '.join(PART_SHAPES)}, got {self.shape!r}")
        if len(self.size) != (3 if self.shape == "box" else 2) or min(self.size) <= 0:
            raise ValueError(f"a {self.shape} part's size is {'(x, y, z)' if self.shape == 'box' else '(radius, height)'}"
                             f" in metres, all positive; got {self.size!r}")

    @property
    def volume(self) -> float:
        if self.shape == "box":
            return float(np.prod(self.size))
        r, h = self.size
        return float(np.pi * r * r * h)

    def corners(self) -> np.ndarray:
        """(8, 3) corners of the part's bounding box in the object's frame."""
        from srg.geometry import quat_to_matrix

        if self.shape == "box":
            half = np.asarray(self.size, float) / 2
        else:
            half = np.array([self.size[0], self.size[0], self.size[1] / 2])
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        return np.asarray(self.pos) + (signs * half) @ quat_to_matrix(self.quat).T


@dataclass(frozen=True)
class CompoundObject:
    """A rigid object made of boxes and cylinders, which both engines simulate alike (no concave
    mesh collision, which one engine handles and the other does not). Its mass is spread over
    the parts by volume."""

    name: str
    parts: tuple[Part, ...]
    mass: float
    friction: float
    rgba: tuple[float, float, float, float]

    def __post_init__(self):
        if not self.parts:
            raise ValueError(f"compound object {self.name!r} has no parts")
        if len(self.parts) > MAX_COMPOUND_PARTS:
            raise ValueError(f"compound object {self.name!r} has {len(self.parts)} parts; both engines load at most "
                             f"{MAX_COMPOUND_PARTS} (PyBullet's shape arrays)")

    @property
    def size(self) -> tuple[float, float, float]:
        """Full extents of the bounding box, in the object's frame."""
        pts = np.concatenate([p.corners() for p in self.parts])
        return tuple(float(v) for v in pts.max(0) - pts.min(0))

    @property
    def rest_height(self) -> float:
        return float(-np.concatenate([p.corners() for p in self.parts])[:, 2].min())

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) corner of the bounding box, in the object's frame."""
        pts = np.concatenate([p.corners() for p in self.parts])
        return pts.min(0), pts.max(0)

    def part_masses(self) -> list[float]:
        volumes = np.array([p.volume for p in self.parts])
        return [float(v) for v in self.mass * volumes / volumes.sum()]


@dataclass(frozen=True)
class Lighting:
    direction: tuple[float, float, float] = (-0.35, 0.25, -1.0)  # the way the light travels
    # bright lab lighting: the lit desk top renders at ~212 in MuJoCo and ~225 in PyBullet
    # (TinyRenderer's specular term is stronger); see srg/camera.py for why that matters
    ambient: float = 0.38
    diffuse: float = 0.69
    specular: float = 0.08
    shadows: bool = True


@dataclass(frozen=True)
class PhysicsSpec:
    timestep: float = 0.002  # 500 Hz in both engines
    control_hz: float = 10.0
    gravity: float = -9.81

    @property
    def substeps(self) -> int:
        return int(round(1.0 / (self.control_hz * self.timestep)))


@dataclass(frozen=True)
class SceneSpec:
    objects: tuple[BoxObject | CompoundObject, ...]
    cameras: tuple[CameraSpec, ...]
    lighting: Lighting = Lighting()
    physics: PhysicsSpec = PhysicsSpec()
    table_size: tuple[float, float, float] = (1.3, 1.2, 0.05)  # full extents
    table_centre_xy: tuple[float, float] = (0.35, 0.0)
    table_rgba: tuple[float, float, float, float] = (0.82, 0.76, 0.68, 1.0)  # a light desk top
    floor_z: float = -0.75
    floor_rgba: tuple[float, float, float, float] = (0.42, 0.42, 0.45, 1.0)

    def camera(self, name: str) -> CameraSpec:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"unknown camera {name!r}; cameras: {', '.join(c.name for c in self.cameras)}")

    def seg_id(self, object_name: str) -> int:
        names = [o.name for o in self.objects]
        return FIRST_OBJECT_SEG_ID + names.index(object_name)


def object_parameters(o: BoxObject | CompoundObject) -> dict:
    """What a result records of an object (the backends' `physics_parameters`)."""
    out = {"mass": o.mass, "friction": o.friction, "size": list(o.size)}
    if isinstance(o, CompoundObject):
        out["parts"] = [{"shape": p.shape, "size": list(p.size), "pos": list(p.pos), "quat": list(p.quat)}
                        for p in o.parts]
    return out
