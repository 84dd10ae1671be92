import pytest

from srg.presets import PRESET_DIR, PRESETS, ConfigError, load_preset


@pytest.mark.parametrize("name", PRESETS.names())
def test_every_preset_loads(name):
    p = PRESETS.get(name)
    assert p.name == name and p.sim.image_height > 0 and p.data.demos_per_task > 0
    assert 0 < p.perception.train_fraction < 1 and p.perception.depth_steps > 0


# (text replaced in the smoke preset, by what, the error it must raise)
BAD_PRESETS = [
    ("image_width = 80", "image_width = 80\nshadows = 3", r"mine.toml.*\[sim\].*shadows"),
    ("image_height = 60", 'image_height = "big"', "image_height.*int"),
    ("[data]\ndemos_per_task = 4\n", "", "missing.*data"),
    ("[eval]", 'precision = "fp16"\n\n[eval]', r"mine.toml.*precision.*auto, fp32, bf16.*fp16"),
    ("[policy]", 'precision = "fp8"\n\n[policy]', r"mine.toml.*\[perception\] precision.*auto, fp32, bf16.*fp8"),
    ("train_seeds = 1", "train_seeds = 1\nbackbone_width = 0.3", r"mine.toml.*backbone_width one of 1.0, 0.5, 0.25"),
    ('backbone = "resnet10"', 'backbone = "resnet50"', r"mine.toml.*backbone must be one of"),
    # numbers below 1 that would divide by zero, train on nothing or stop the renderer
    ("checkpoint_every = 2", "checkpoint_every = 0", r"mine.toml.*\[policy\] checkpoint_every must be at least 1, got 0"),
    ("steps = 4", "steps = 0", r"mine.toml.*\[policy\] steps must be at least 1"),
    ("batch = 2", "batch = 0", r"mine.toml.*\[policy\] batch must be at least 1"),
    ("image_height = 60", "image_height = 0", r"mine.toml.*\[sim\] image_height must be at least 1"),
    ("demos_per_task = 4", "demos_per_task = 0", r"mine.toml.*\[data\] demos_per_task must be at least 1"),
    ("train_fraction = 0.5", "train_fraction = 1.0", r"mine.toml.*train_fraction must be between 0 and 1"),
    ("[policy]", 'training_images = "test_exposures"\n\n[policy]',
     r"mine.toml.*training_images.*nominal, exposure_sweep"),
    ("train_seeds = 1", "train_seeds = 0", r"mine.toml.*train_seeds.*at least 1"),
    ("train_seeds = 1", 'train_seeds = 1\ntrain_seeds_of = {"pickbig/nope" = 3}', r"train_seeds_of.*'pickbig/nope'"),
    ("train_seeds = 1", 'train_seeds = 1\ntrain_seeds_of = {"nope/dp" = 3}', r"train_seeds_of.*'nope/dp'"),
    ("train_seeds = 1", 'train_seeds = 1\ntrain_seeds_of = {"dp" = 0}', r"train_seeds_of.*at least 1"),
    ("train_seeds = 1", 'train_seeds = 1\ntrain_seeds_of = {"dp" = "3"}', r"train_seeds_of.*table of int"),
    ("max_steps = 20", "max_steps = -1", r"mine.toml.*max_steps"),
    ("train_seeds = 1", 'train_seeds = 1\ntrain_tasks = "pickbig"', r"train_tasks.*array of str"),
    ("train_seeds = 1", 'train_seeds = 1\ntrain_tasks = ["pickbig", "nope"]', r"mine.toml.*train_tasks.*registered"),
    ("train_seeds = 1", 'train_seeds = 1\ntrain_tasks = ["pickbig", "pickbig"]', r"train_tasks.*once each"),
    ('name = "mine"', 'name = "other"', "match the file name"),
]


def test_bad_preset_files_name_the_file_and_key(tmp_path):
    good = (PRESET_DIR / "smoke.toml").read_text().replace('name = "smoke"', 'name = "mine"')
    f = tmp_path / "mine.toml"
    for old, new, error in BAD_PRESETS:
        assert old in good, old
        f.write_text(good.replace(old, new))
        with pytest.raises(ConfigError, match=error):
            load_preset(f)
    f.write_text(good.replace("lr = 0.002", "lr = 1"))  # an int where a float is expected is fine
    assert load_preset(f).perception.lr == 1.0
    f.write_text("name = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_preset(f)
    f.write_bytes(b'name = "mine"\n# caf\xe9 in Latin-1\n')
    with pytest.raises(ConfigError, match=r"mine.toml: not UTF-8 text"):
        load_preset(f)


def test_an_extending_preset_changes_only_what_it_sets(tmp_path):
    (tmp_path / "base.toml").write_text((PRESET_DIR / "smoke.toml").read_text().replace('name = "smoke"', 'name = "base"'))
    (tmp_path / "abl.toml").write_text('extends = "base"\nname = "abl"\ndescription = "an ablation"\n'
                                       '[perception]\ntraining_images = "exposure_sweep"\n')
    base, abl = load_preset(tmp_path / "base.toml"), load_preset(tmp_path / "abl.toml")
    assert abl.extends == "base" and abl.perception.training_images == "exposure_sweep"
    assert abl.perception.depth_steps == base.perception.depth_steps and abl.policy == base.policy
    assert abl.sim == base.sim and abl.eval == base.eval
    (tmp_path / "abl.toml").write_text('extends = "nowhere"\nname = "abl"\n')
    with pytest.raises(ConfigError, match="abl.toml.*nowhere"):
        load_preset(tmp_path / "abl.toml")
    (tmp_path / "abl.toml").write_text('extends = "abl"\nname = "abl"\n')
    with pytest.raises(ConfigError, match="cycle"):
        load_preset(tmp_path / "abl.toml")
    (tmp_path / "abl.toml").write_text('extends = "base"\nname = "abl"\ndescription = "x"\n[perception]\ndepth_stepz = 1\n')
    with pytest.raises(ConfigError, match="abl.toml.*depth_stepz"):
        load_preset(tmp_path / "abl.toml")


def test_a_shared_policy_serves_every_task_it_lists():
    from srg.tasks import TASKS

    shared = PRESETS.get("cpu-multitask")
    assert len(shared.policy.train_tasks) > 1 and set(shared.policy.train_tasks) <= set(TASKS.names())
    for task in shared.policy.train_tasks:
        assert shared.training_tasks(task) == shared.policy.train_tasks
    assert PRESETS.get("cpu").training_tasks("pickbig") == ("pickbig",)



def test_train_seeds_of_names_one_tasks_model_or_every_tasks():
    from dataclasses import replace

    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    base = PRESETS.get("smoke")
    task, other_task = TASKS.names()[0], TASKS.names()[-1]
    v, other = VARIANTS.names()[0], VARIANTS.names()[-1]
    preset = replace(base, policy=replace(base.policy, train_seeds=1,
                                          train_seeds_of={v: 2, f"{task}/{v}": 3}))
    assert preset.swept_seeds(task, v) == 3  # the task's own key wins over the variant's
    if other_task != task:
        assert preset.swept_seeds(other_task, v) == 2
    if other != v:
        assert preset.swept_seeds(task, other) == 1
