"""The YAML files in config/ mirror the core's defaults, and bad values are refused by name."""

import dataclasses
from pathlib import Path

import pytest
import yaml

from planar_batting_ros.core.config import (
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
    ({"camera": {"rate": 0.0}}, "camera.rate"),
    ({"serve": {"x_range": [7.0, 1.0]}}, "serve.x_range"),
    ({"gravityy": [0.0, -1.0]}, "gravityy"),
    ({"goal": {"deltas": []}}, "goal.deltas"),
])
def test_bad_world_values_name_the_key(data, culprit):
    with pytest.raises(ConfigError, match=culprit.replace(".", r"\.")):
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
