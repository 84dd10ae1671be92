"""The Panda asset both simulators load: pybullet_data's URDF with lighter visual meshes.

pybullet_data's Panda visual meshes hold ~100k triangles. Both CPU rasterisers pay for every
one of them in every pass of every frame: TinyRenderer (PyBullet) draws the scene twice with
shadows and MuJoCo three times (base, shadow map, shadowed light), which makes a 160x120 frame
cost 30-50 ms. At the harness's resolutions a pixel spans ~5 mm on the arm, far coarser than
those meshes' detail, so each visual mesh is simplified with quadric error metrics
(Garland & Heckbert, via fast-simplification) to `KEEP_FRACTION` of its triangles, which
keeps the silhouette and the large surfaces where clustering-style methods facet them. The
materials' colours are kept by splitting each mesh per colour, and a derived URDF references
the simplified meshes. The collision meshes, inertias, joints and limits are pybullet_data's,
untouched. Both backends load the same derived URDF, so both simulators show the same robot.

The derived asset is written once into a cache folder keyed by the source files and the
generator's parameters, to a temporary folder that is then renamed (never half-written).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from srg.sim.robot import panda_urdf_path

KEEP_FRACTION = 0.05  # of each visual mesh's triangles: ~100k -> ~6k for the whole arm
MIN_TRIANGLES = 300  # small meshes (fingers, LEDs) are kept as they are below this
GENERATOR_VERSION = "2"
# Corners whose face normal differs from the smoothed vertex normal by more than this keep the
# face normal, so the simplified links keep their hard edges.
CREASE_COS = np.cos(np.radians(45))


def cache_dir() -> Path:
    return Path(os.environ.get("SRG_CACHE_DIR", Path.home() / ".cache" / "srg"))


def _read_mtl_colours(mtl_path: Path) -> dict[str, tuple[float, float, float]]:
    colours, current = {}, None
    if not mtl_path.exists():
        return colours
    for line in mtl_path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "newmtl":
            current = parts[1]
        elif parts[0] == "Kd" and current is not None:
            colours[current] = tuple(float(v) for v in parts[1:4])
    return colours


def read_obj(path: Path) -> tuple[np.ndarray, dict[tuple[float, float, float], np.ndarray]]:
    """Vertices and triangles grouped by material colour (Kd); polygons are fan-triangulated."""
    vertices, groups = [], {}
    colours: dict[str, tuple[float, float, float]] = {}
    colour = (1.0, 1.0, 1.0)
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            vertices.append([float(v) for v in parts[1:4]])
        elif parts[0] == "mtllib":
            colours.update(_read_mtl_colours(path.parent / parts[1]))
        elif parts[0] == "usemtl":
            colour = colours.get(parts[1], (1.0, 1.0, 1.0))
        elif parts[0] == "f":
            idx = [int(p.split("/")[0]) for p in parts[1:]]
            idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
            for k in range(1, len(idx) - 1):
                groups.setdefault(colour, []).append((idx[0], idx[k], idx[k + 1]))
    return np.array(vertices), {c: np.array(f, dtype=np.int64) for c, f in groups.items()}


def simplify_mesh(vertices: np.ndarray, faces: np.ndarray, keep_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Quadric-error simplification of one triangle mesh to about `keep_fraction` of its faces."""
    import fast_simplification

    used, compact = np.unique(faces, return_inverse=True)
    v = vertices[used].astype(np.float32)
    f = compact.reshape(faces.shape).astype(np.int32)
    target = max(MIN_TRIANGLES, int(len(f) * keep_fraction))
    if len(f) <= target:
        return vertices[used], compact.reshape(faces.shape)
    v2, f2 = fast_simplification.simplify(v, f, target_reduction=1.0 - target / len(f))
    return v2.astype(np.float64), f2.astype(np.int64)


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """OBJ with per-corner normals: smoothed across soft edges, the face normal across creases."""
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area-weighted
    vert_n = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(vert_n, faces[:, k], face_n)
    vert_n /= np.maximum(np.linalg.norm(vert_n, axis=1, keepdims=True), 1e-12)
    face_unit = face_n / np.maximum(np.linalg.norm(face_n, axis=1, keepdims=True), 1e-12)
    normals = [vert_n]
    corner_normal = faces.copy()
    for k in range(3):
        crease = np.einsum("ij,ij->i", vert_n[faces[:, k]], face_unit) < CREASE_COS
        corner_normal[crease, k] = len(vertices) + np.nonzero(crease)[0]
    normals.append(face_unit)
    normals = np.concatenate(normals)
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in normals]
    lines += [f"f {a + 1}//{na + 1} {b + 1}//{nb + 1} {c + 1}//{nc + 1}"
              for (a, b, c), (na, nb, nc) in zip(faces, corner_normal)]
    path.write_text("\n".join(lines) + "\n")


def _source_key(src_urdf: Path) -> str:
    h = hashlib.sha256(f"{GENERATOR_VERSION}:{KEEP_FRACTION}:{MIN_TRIANGLES}".encode())
    for p in sorted(src_urdf.parent.rglob("*")):
        if p.is_file():
            h.update(f"{p.relative_to(src_urdf.parent)}:{p.stat().st_size}".encode())
    return h.hexdigest()[:12]


def _build(src_urdf: Path, out: Path) -> None:
    src_dir = src_urdf.parent
    tree = ET.parse(src_urdf)
    (out / "meshes").mkdir(parents=True)
    for link in tree.getroot().iter("link"):
        visuals = link.findall("visual")
        for visual in visuals:
            mesh = visual.find("geometry/mesh")
            mesh_path = src_dir / mesh.get("filename").replace("package://", "")
            vertices, groups = read_obj(mesh_path)
            link.remove(visual)
            for k, (colour, faces) in enumerate(sorted(groups.items())):
                v, f = simplify_mesh(vertices, faces, KEEP_FRACTION)
                name = f"{link.get('name')}_{mesh_path.stem}_{k}.obj"
                write_obj(out / "meshes" / name, v, f)
                new_visual = ET.SubElement(link, "visual")
                if visual.find("origin") is not None:
                    new_visual.append(visual.find("origin"))
                geometry = ET.SubElement(new_visual, "geometry")
                ET.SubElement(geometry, "mesh", filename=str((out / "meshes" / name).resolve()))
                material = ET.SubElement(new_visual, "material", name=f"{link.get('name')}_mat{k}")
                ET.SubElement(material, "color", rgba=f"{colour[0]} {colour[1]} {colour[2]} 1")
        for collision in link.findall("collision"):
            mesh = collision.find("geometry/mesh")
            if mesh is not None:
                mesh.set("filename", str((src_dir / mesh.get("filename").replace("package://", "")).resolve()))
    tree.write(out / "panda.urdf")


def panda_asset_urdf() -> Path:
    """Path to the derived Panda URDF (absolute mesh paths), building it on first use."""
    src = panda_urdf_path()
    target = cache_dir() / f"panda_{_source_key(src)}"
    if not (target / "panda.urdf").exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=".tmp_panda_"))
        try:
            # mesh paths inside the URDF must name the final folder, not the temporary one
            _build(src, tmp)
            text = (tmp / "panda.urdf").read_text().replace(str(tmp.resolve()), str(target.resolve()))
            (tmp / "panda.urdf").write_text(text)
            try:
                tmp.rename(target)
            except OSError:  # another process finished first
                shutil.rmtree(tmp, ignore_errors=True)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return target / "panda.urdf"


def asset_triangle_counts(urdf: Path) -> dict[str, int]:
    counts = {}
    for mesh in ET.parse(urdf).getroot().iter("mesh"):
        p = Path(mesh.get("filename"))
        counts[p.name] = sum(1 for line in p.read_text().splitlines() if line.startswith("f "))
    return counts
