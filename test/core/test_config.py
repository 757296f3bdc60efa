"""The YAML files in config/ mirror the core's defaults, and bad values are refused by name."""

import dataclasses
import re
from pathlib import Path

import pytest
import yaml

from planar_batting_ros.core.config import (
    OLD_CAMERA_FORM,
    CameraConfig,
    WorldConfig,
    load_world_config,
    world_config_from_dict,
    world_config_to_dict,
)
from planar_batting_ros.core.estimator import EstimatorConfig
from planar_batting_ros.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_world_yaml_is_the_default_world():
    assert load_world_config(CONFIG / "world.yaml") == WorldConfig()


def test_paper_world_is_the_default_world_but_its_camera():
    """DESIGN §3: the paper's literal rig, ``side`` alone with endpoint noise 0.1, and nothing
    else changed (so every difference between the two worlds' results is the camera's)."""
    paper = load_world_config(CONFIG / "paper_world.yaml")
    assert dataclasses.replace(paper, cameras=WorldConfig().cameras) == WorldConfig()
    side = dataclasses.replace(WorldConfig().camera("side"), noise_stddev=0.1)
    assert paper.cameras == (side,)


def test_the_default_world_has_designs_two_cameras():
    world = WorldConfig()
    assert [camera.name for camera in world.cameras] == ["side", "overhead"]
    assert world.camera("side").axis == (1.0, 0.0)
    assert world.camera("overhead").axis == (0.0, -1.0)
    with pytest.raises(ConfigError, match="no camera named 'front'.*side, overhead"):
        world.camera("front")


def test_old_camera_form_says_what_to_write_instead(tmp_path):
    old = tmp_path / "old_world.yaml"
    old.write_text("camera:\n  center: [-8.0, 2.5]\n  noise_stddev: 0.1\n")
    with pytest.raises(ConfigError) as caught:
        load_world_config(old)
    assert str(caught.value) == OLD_CAMERA_FORM
    assert "\n" not in OLD_CAMERA_FORM and "cameras:" in OLD_CAMERA_FORM
    # What it says to write is itself a valid world file.
    suggested = OLD_CAMERA_FORM.split("e.g. ", 1)[1]
    assert load_world_config_text(tmp_path, suggested).cameras[0].noise_stddev == 0.1


def load_world_config_text(tmp_path, text: str) -> WorldConfig:
    path = tmp_path / "world.yaml"
    path.write_text(text)
    return load_world_config(path)


def test_a_camera_names_name_center_and_direction_and_the_rest_default(tmp_path):
    world = load_world_config_text(
        tmp_path, "cameras: [{name: front_2, center: [4, -9], direction: [0, 1]}]")
    default = CameraConfig()
    assert world.cameras == (dataclasses.replace(default, name="front_2", center=(4.0, -9.0),
                                                 direction=(0.0, 1.0)),)
    for missing in ("name", "center", "direction"):
        entry = {"name": "front", "center": [4, -9], "direction": [0, 1]}
        del entry[missing]
        with pytest.raises(ConfigError, match=rf"^cameras\[0\]\.{missing} is missing"):
            world_config_from_dict({"cameras": [entry]})


def test_integers_are_read_as_floats_and_an_empty_file_is_the_default_world(tmp_path):
    world = load_world_config_text(tmp_path, "bat: {length: 6}\ngravity: [0, -2]\n")
    assert world.bat.length == 6.0 and type(world.bat.length) is float
    assert world.gravity == (0.0, -2.0) and all(type(g) is float for g in world.gravity)
    assert load_world_config_text(tmp_path, "") == WorldConfig()
    assert load_world_config_text(tmp_path, "# nothing but a comment\n") == WorldConfig()
    with pytest.raises(ConfigError, match="the world file must be a mapping"):
        load_world_config_text(tmp_path, "[]")


def test_world_round_trips_through_a_dict():
    assert world_config_from_dict(world_config_to_dict(WorldConfig())) == WorldConfig()


def test_estimator_yaml_is_the_default_filter():
    values = yaml.safe_load((CONFIG / "estimator.yaml").read_text())["estimator"][
        "ros__parameters"]
    defaults = EstimatorConfig()
    assert set(values) == {f.name for f in dataclasses.fields(EstimatorConfig)}
    for name, value in values.items():
        expected = getattr(defaults, name)
        assert (tuple(value) if isinstance(value, list) else value) == expected, name


@pytest.mark.parametrize("data, culprit", [
    ({"restitution": 1.5}, "restitution"),
    ({"bat": {"length": -1.0}}, "bat.length"),
    ({"cameras": [{"name": "side", "center": [0, 0], "direction": [1, 0], "rate": 0.0}]},
     "cameras[0].rate"),
    ({"serve": {"x_range": [7.0, 1.0]}}, "serve.x_range"),
    ({"gravityy": [0.0, -1.0]}, "gravityy"),
    ({"goal": {"deltas": []}}, "goal.deltas"),
])
def test_bad_world_values_name_the_key(data, culprit):
    with pytest.raises(ConfigError, match=re.escape(culprit)):
        world_config_from_dict(data)


def test_unreadable_world_file_is_one_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_world_config(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("bat: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_world_config(broken)


@pytest.mark.parametrize("field, value", [
    ("particle_count", 3), ("particle_count", 2.5), ("roughening", -0.1),
    ("resampling", "stratified"), ("likelihood_floor", 0.9), ("random_seed", -2),
])
def test_bad_estimator_values_name_the_parameter(field, value):
    with pytest.raises(ConfigError, match=field):
        dataclasses.replace(EstimatorConfig(), **{field: value}).validate()
