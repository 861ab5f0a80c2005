"""Configuration: defaults load, user files overlay, every kind of bad value is refused."""

import pytest

from beesight.companion.config import DEFAULT_CONFIG_PATH, BeesightConfig, load_config
from beesight.config.errors import ConfigError
from beesight.vision.config import PreprocessConfig, RegionsConfig, VisionConfig


def test_default_file_matches_the_dataclass_defaults():
    assert load_config() == BeesightConfig()
    assert DEFAULT_CONFIG_PATH.name == "default.toml"


def test_partial_user_file_overrides_only_its_keys(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[vision.flow]\nmethod = "dis"\n[vision.regions]\ntrim_count = 5\n')
    cfg = load_config(path)
    assert cfg.vision.flow.method == "dis"
    assert cfg.vision.regions.trim_count == 5
    assert cfg.vision.preprocess == VisionConfig().preprocess
    assert cfg.camera.width_px == 320


@pytest.mark.parametrize(
    ("text", "key", "allowed"),
    [
        ('[vision.flow]\nmethod = "optic"\n', "vision.flow.method", "one of 'lucas_kanade'"),
        (
            "[vision.flow.lucas_kanade]\nwindow_px = 1\n",
            "vision.flow.lucas_kanade.window_px",
            ">= 3 and <= 61",
        ),
        ("[vision.regions]\nbogus = 1\n", "vision.regions.bogus", "unknown key"),
        ("[visionn]\nx = 1\n", "visionn", "unknown key"),
        ('[camera]\nfps = "ten"\n', "camera.fps", "must be a number"),
        ("[camera]\nwidth_px = 320.5\n", "camera.width_px", "must be an integer"),
        ("[vision.derotation]\nenabled = 1\n", "vision.derotation.enabled", "true or false"),
        (
            "[vision.regions]\nsplit_fractions = [0.5, 0.6, 0.1]\n",
            "vision.regions.split_fractions",
            "must sum to 1",
        ),
        (
            "[vision.regions]\nsplit_fractions = [0.5, 0.5]\n",
            "vision.regions.split_fractions",
            "must have 3 items",
        ),
        ("[vision.regions]\nrows = [0.8, 0.2]\n", "vision.regions.rows", "top < bottom"),
        (
            "[vision.preprocess]\nblur_kernel_px = 4\n",
            "vision.preprocess.blur_kernel_px",
            "must be odd",
        ),
        ("[vision.flow.horn_schunck]\nalpha = nan\n", "vision.flow.horn_schunck.alpha", "finite"),
        ("[vision]\nflow = 3\n", "vision.flow", "must be a table"),
    ],
)
def test_bad_values_name_file_key_and_what_is_allowed(tmp_path, text, key, allowed):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert str(path) in msg
    assert f"'{key}'" in msg
    assert allowed in msg
    assert err.value.key == key


def test_missing_and_malformed_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[vision\n")
    with pytest.raises(ConfigError, match="not valid TOML") as err:
        load_config(bad)
    assert str(bad) in str(err.value)


def test_sections_built_in_code_are_validated_too():
    with pytest.raises(ConfigError, match="trim_count"):
        RegionsConfig(trim_count=-1)
    with pytest.raises(ConfigError, match="equalization"):
        PreprocessConfig(equalization="fancy")
