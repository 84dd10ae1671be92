"""repro/demo_digest.py: two recordings of the same seeds digest alike, whatever their zip files'
bytes, and a changed array does not; the earlier records at the same commit are compared."""

import numpy as np
import pytest

from srg.data.demos import read_manifest, record_demos

from conftest import SMALL_IMAGE, load_repro_script


@pytest.fixture(scope="module")
def digest():
    return load_repro_script("demo_digest")


def test_the_same_seeds_recorded_twice_digest_alike_and_a_changed_array_does_not(tmp_path, digest):
    first, second = tmp_path / "first", tmp_path / "second"
    for out in (first, second):
        record_demos("pickbig", "mujoco", 2, out, image_size=SMALL_IMAGE, progress=False)
    assert digest.demo_set_digest(first) == digest.demo_set_digest(second)
    assert digest.demo_set_digest(first)["episodes"] == 2

    path = second / read_manifest(second)[1]["file"]
    with np.load(path) as episode:
        arrays = dict(episode)
    np.savez(path, **arrays)  # other zip bytes (uncompressed), the same arrays
    assert digest.demo_set_digest(first) == digest.demo_set_digest(second)
    arrays["action"] = arrays["action"] + np.float32(1e-6)
    np.savez(path, **arrays)
    assert digest.demo_set_digest(first)["sha256"] != digest.demo_set_digest(second)["sha256"]


def test_each_set_is_compared_with_the_earlier_records_at_its_commit(digest):
    new = {"sets": {"mujoco/pickbig": {"git_commit": "c", "sha256": "a"},
                    "mujoco/pickcup": {"git_commit": "c", "sha256": "b"},
                    "pybullet/pickbig": {"git_commit": "c", "sha256": "d"}}}
    earlier = [{"sets": {"mujoco/pickbig": {"git_commit": "c", "sha256": "a"},
                         "mujoco/pickcup": {"git_commit": "c", "sha256": "x"},
                         "pybullet/pickbig": {"git_commit": "other", "sha256": "y"}}}]
    assert digest.compare(new, earlier) == {"mujoco/pickbig": "same", "mujoco/pickcup": "differs",
                                            "pybullet/pickbig": "new"}
