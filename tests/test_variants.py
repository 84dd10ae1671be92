import shutil

import pytest

from srg.config import ConfigError
from srg.variants import ABLATIONS_DIR, PAPER_ORDER, VARIANTS, load_variant, variant_registry


@pytest.mark.parametrize("name", VARIANTS.names())
def test_every_variant_file_loads(name):
    v = VARIANTS.get(name)
    assert v.name == name and v.display_name


def test_the_papers_five_variants():
    assert set(PAPER_ORDER) <= set(VARIANTS.names())
    shown = {n: VARIANTS.get(n).display_name for n in PAPER_ORDER}
    assert shown == {"dp": "DP", "depth": "+Depth", "augfusion": "+AugFusion", "graspprompt": "+GraspPrompt",
                     "full": "Ours"}
    full, dp = VARIANTS.get("full"), VARIANTS.get("dp")
    assert full.inputs.depth and full.inputs.grasp_prompt and full.augmentation.name == "augfusion"
    assert not dp.inputs.depth and not dp.inputs.grasp_prompt and dp.augmentation.name == "none"
    # extends changes only what the child says
    assert VARIANTS.get("depth").inputs.depth and VARIANTS.get("depth").augmentation == dp.augmentation
    assert VARIANTS.get("depth").depth.eval == "student"
    assert not full.inputs.wrist_depth and full.augmentation.prob == 0.5  # the defaults, and why: srg.variants


@pytest.fixture
def folder(tmp_path):
    shutil.copy(ABLATIONS_DIR / "dp.toml", tmp_path / "dp.toml")
    return tmp_path


def write(folder, name, body):
    p = folder / f"{name}.toml"
    p.write_text(f'name = "{name}"\ndisplay_name = "X"\nextends = "dp"\n' + body)
    return p


def test_a_new_file_is_picked_up(folder):
    write(folder, "mine", "[grasp]\nsmooth = true\n")
    reg = variant_registry(folder)
    assert reg.names() == ["dp", "mine"] and reg.get("mine").grasp.smooth


@pytest.mark.parametrize("body, message", [
    ("[inputs]\nlidar = true\n", r"mine.toml \[inputs\].*lidar.*valid keys"),
    ("[inputs]\ndepth = 1\n", r"mine.toml \[inputs\].*depth.*bool"),
    ('[augmentation]\nname = "cutout"\n', r"mine.toml.*augmentation.name.*augfusion"),
    ('[depth]\neval = "zoedepth"\n', r"mine.toml.*depth.eval.*student"),
    ('[grasp]\neval = "graspnet"\n', r"mine.toml.*grasp.eval.*learned"),
    # training always uses the teacher depth and the annotated boxes: no training provider to choose
    ('[depth]\ntrain = "student"\n', r"mine.toml \[depth\].*train"),
    ("colour = 3\n", r"mine.toml.*colour"),
    ("[inputs]\nrgb = false\n", r"every input off"),
    ("[inputs]\nwrist_depth = true\n", r"mine.toml.*wrist_depth.*needs inputs.depth"),
    ('[augmentation]\nname = "augfusion"\nprob = 1.5\n', r"mine.toml.*augmentation.prob.*\[0, 1\]"),
])
def test_malformed_variants_name_the_file_key_and_choices(folder, body, message):
    with pytest.raises(ConfigError, match=message):
        load_variant(write(folder, "mine", body))


def test_bad_extends_and_names(folder):
    p = folder / "orphan.toml"
    p.write_text('name = "orphan"\ndisplay_name = "X"\nextends = "nope"\n')
    with pytest.raises(ConfigError, match="unknown variant 'nope'.*dp"):
        load_variant(p)
    (folder / "a.toml").write_text('name = "a"\ndisplay_name = "A"\nextends = "b"\n')
    (folder / "b.toml").write_text('name = "b"\ndisplay_name = "B"\nextends = "a"\n')
    with pytest.raises(ConfigError, match="cycle"):
        load_variant(folder / "a.toml")
    p = folder / "wrong.toml"
    p.write_text('name = "right"\ndisplay_name = "X"\n')
    with pytest.raises(ConfigError, match="match the file name"):
        load_variant(p)


@pytest.mark.parametrize("name", VARIANTS.names())
def test_what_a_variant_reads_is_declared_once_and_everything_derives_from_it(name):
    """The policy's streams, the sweep's providers, the perception it needs trained and the
    weights its model hash covers all come from `Variant.reads`."""
    from srg.policy.policy import config_for_variant

    v = VARIANTS.get(name)
    reads = v.reads
    enc = config_for_variant(v).encoder
    assert (enc.use_rgb, enc.use_depth, enc.use_grasp_prompt) == (reads.rgb, bool(reads.depth_stream), reads.grasp_prompt)
    if reads.depth_stream:
        assert tuple(enc.depth_cameras) == reads.depth_stream
    # the evaluation estimates depth wherever the policy or the prompt needs it, and only there
    assert (reads.depth_provider is not None) == bool(reads.estimated_cameras)
    assert set(reads.depth_stream) <= set(reads.estimated_cameras)
    assert ("front" in reads.estimated_cameras) == (bool(reads.depth_stream) or reads.grasp_prompt)
    assert (reads.prompt_provider is not None) == reads.grasp_prompt
    for kind in reads.trained_perception:
        assert {"depth": reads.depth_provider, "grasp": reads.prompt_provider}[kind] is not None
