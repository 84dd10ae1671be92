import pytest

from srg.presets import PRESET_DIR, PRESETS, ConfigError, load_preset


@pytest.mark.parametrize("name", PRESETS.names())
def test_every_preset_loads(name):
    p = PRESETS.get(name)
    assert p.name == name and p.sim.image_height > 0 and p.data.demos_per_task > 0
    assert 0 < p.perception.train_fraction < 1 and p.perception.depth_steps > 0


def test_bad_preset_files_name_the_file_and_key(tmp_path):
    good = (PRESET_DIR / "smoke.toml").read_text().replace('name = "smoke"', 'name = "mine"')
    f = tmp_path / "mine.toml"
    f.write_text(good.replace("image_width = 80", "image_width = 80\nshadows = 3"))
    with pytest.raises(ConfigError, match=r"mine.toml.*\[sim\].*shadows"):
        load_preset(f)
    f.write_text(good.replace("image_height = 60", 'image_height = "big"'))
    with pytest.raises(ConfigError, match="image_height.*int"):
        load_preset(f)
    f.write_text(good.replace("[data]\ndemos_per_task = 4\n", ""))
    with pytest.raises(ConfigError, match="missing.*data"):
        load_preset(f)
    f.write_text(good.replace("[eval]", 'precision = "fp16"\n\n[eval]'))
    with pytest.raises(ConfigError, match=r"mine.toml.*precision.*fp32, bf16.*fp16"):
        load_preset(f)
    f.write_text(good.replace("[policy]", 'training_images = "test_exposures"\n\n[policy]'))
    with pytest.raises(ConfigError, match=r"mine.toml.*training_images.*nominal, exposure_sweep"):
        load_preset(f)
    f.write_text(good.replace("train_seeds = 1", "train_seeds = 0"))
    with pytest.raises(ConfigError, match=r"mine.toml.*train_seeds.*at least 1"):
        load_preset(f)
    f.write_text(good.replace("lr = 0.002", "lr = 1"))  # an int where a float is expected is fine
    assert load_preset(f).perception.lr == 1.0
    f.write_text(good.replace('name = "mine"', 'name = "other"'))
    with pytest.raises(ConfigError, match="match the file name"):
        load_preset(f)
    f.write_text("name = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_preset(f)
