import numpy as np

from srg.sim.assets import asset_triangle_counts, panda_asset_urdf, read_obj, simplify_mesh
from srg.sim.robot import panda_urdf_path


def test_simplified_meshes_are_lighter_but_keep_their_extent():
    src = panda_urdf_path().parent / "meshes" / "visual" / "link5.obj"
    v, groups = read_obj(src)
    for faces in groups.values():
        nv, nf = simplify_mesh(v, faces, 0.05)
        if len(faces) > 6000:
            assert len(nf) < 0.1 * len(faces)
        used = v[np.unique(faces)]
        assert np.allclose(nv.min(0), used.min(0), atol=0.01) and np.allclose(nv.max(0), used.max(0), atol=0.01)
        assert nf.min() >= 0 and nf.max() < len(nv)


def test_derived_urdf_references_existing_meshes():
    urdf = panda_asset_urdf()
    counts = asset_triangle_counts(urdf)
    assert sum(counts.values()) < 15_000  # from ~100k in pybullet_data's visual meshes
    assert all(n > 0 for n in counts.values())
