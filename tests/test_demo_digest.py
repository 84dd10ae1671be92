"""repro/probes/demo_digest.py: two recordings of the same seeds digest alike, whatever their zip files'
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
    earlier = [{"recorded_at": "t1", "sets": {"mujoco/pickbig": {"git_commit": "c", "sha256": "a"},
                                              "mujoco/pickcup": {"git_commit": "c", "sha256": "x"},
                                              "pybullet/pickbig": {"git_commit": "other", "sha256": "y"}}},
               # a later machine's: the same as the new one's PickCup, not its PickBig
               {"recorded_at": "t2", "sets": {"mujoco/pickbig": {"git_commit": "c", "sha256": "z"},
                                              "mujoco/pickcup": {"git_commit": "c", "sha256": "b"}}}]
    assert digest.compare(new, earlier) == {"mujoco/pickbig": {"t1": "same", "t2": "differs"},
                                            "mujoco/pickcup": {"t1": "differs", "t2": "same"},
                                            "pybullet/pickbig": "new"}


def test_a_set_that_differs_says_in_which_arrays_and_how_many_episodes(tmp_path, digest):
    first, second = tmp_path / "first", tmp_path / "second"
    for out in (first, second):
        record_demos("pickbig", "mujoco", 2, out, image_size=SMALL_IMAGE, progress=False)
    path = second / read_manifest(second)[0]["file"]
    with np.load(path) as episode:
        arrays = dict(episode)
    arrays["front_rgb"] = arrays["front_rgb"] ^ np.uint8(1)  # one episode's images alone, as a renderer might
    np.savez(path, **arrays)

    a, b = digest.demo_set_digest(first), digest.demo_set_digest(second)
    assert a["episode_steps"] == [int(r["steps"]) for r in read_manifest(first)]
    assert digest.where_they_differ(a, b) == " (arrays: front_rgb; episodes: 1 of 2)"
    new = {"sets": {"mujoco/pickbig": {"git_commit": "c", **b}}}
    earlier = [{"sets": {"mujoco/pickbig": {"git_commit": "c", **a}}}]
    assert digest.compare(new, earlier) == {"mujoco/pickbig": {"record 1": "differs (arrays: front_rgb; episodes: 1 of 2)"}}
    assert digest.compare_episodes(first, second) == "differs (arrays: front_rgb; 2 episodes)"
    assert digest.compare_episodes(first, first) == "same"
    # an earlier record without the per-array digests can only say that the set differs
    bare = {k: v for k, v in a.items() if k in ("episodes", "sha256")}
    assert digest.compare(new, [{"sets": {"mujoco/pickbig": {"git_commit": "c", **bare}}}]) == \
        {"mujoco/pickbig": {"record 1": "differs"}}


def test_the_set_recorded_again_by_srg_demos_on_this_machine_is_the_same(tmp_path, digest):
    from srg.layout import SOURCE_ROOT, Layout
    from srg.presets import PRESETS

    layout = Layout("smoke", tmp_path)
    record_demos("pickbig", "mujoco", 1, layout.demos("mujoco", "pickbig"),
                 image_size=PRESETS.get("smoke").image_size, progress=False)
    repeated = digest.repeat(layout, 1, SOURCE_ROOT)
    assert repeated["sets"] == {"mujoco/pickbig": "same"} and repeated["episodes"] == 1
    assert len(repeated["checkout_commit"]) == 40


def test_the_cpu_is_named_with_its_vector_extensions(digest):
    info = digest.cpu()
    assert set(info) == {"model", "flags_sha256", "vector"}
    assert all(f.startswith(("avx", "sse", "fma", "f16c", "amx")) for f in info["vector"])


def test_a_restored_roots_sets_without_their_episodes_are_not_digested(tmp_path, digest):
    from srg.layout import Layout

    layout = Layout("smoke", tmp_path)
    here = layout.demos("mujoco", "pickbig")
    record_demos("pickbig", "mujoco", 1, here, image_size=SMALL_IMAGE, progress=False)
    carried = layout.demos("pybullet", "pickbig")  # what carry_run.py restores of a set: its provenance
    carried.mkdir(parents=True)
    (carried / "provenance.json").write_text((here / "provenance.json").read_text())
    assert [(sim, task) for sim, task, _ in digest.recorded_sets(layout)] == [("mujoco", "pickbig")]
    assert list(digest.record(layout)["sets"]) == ["mujoco/pickbig"]
