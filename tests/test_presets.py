import pytest

from srg.presets import PRESETS, ConfigError, load_preset


@pytest.mark.parametrize("name", PRESETS.names())
def test_every_preset_loads(name):
    p = PRESETS.get(name)
    assert p.name == name and p.sim.image_height > 0 and p.data.demos_per_task > 0


def test_bad_preset_files_name_the_file_and_key(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\ndescription = "x"\n[sim]\nimage_height = 60\nimage_width = 80\nshadows = 3\n'
                 '[data]\ndemos_per_task = 2\n')
    with pytest.raises(ConfigError, match=r"mine.toml.*shadows"):
        load_preset(f)
    f.write_text('name = "mine"\ndescription = "x"\n[sim]\nimage_height = "big"\nimage_width = 80\n'
                 '[data]\ndemos_per_task = 2\n')
    with pytest.raises(ConfigError, match="image_height.*int"):
        load_preset(f)
    f.write_text('name = "other"\ndescription = "x"\n[sim]\nimage_height = 6\nimage_width = 8\n[data]\ndemos_per_task = 2\n')
    with pytest.raises(ConfigError, match="match the file name"):
        load_preset(f)
