"""params.yaml parsing: typed, frozen, strict about unknown keys and types; --set overrides."""

from __future__ import annotations

import dataclasses

import pytest

from pipeline.config import ConfigError, Params, SynthConfig, apply_override, build, load_params
from tests.conftest import PARAMS


def test_repo_params_parse_into_frozen_dataclasses():
    params = load_params(PARAMS)
    assert isinstance(params, Params) and isinstance(params.synth, SynthConfig)
    assert {"tiny", "default"} <= set(params.synth.profiles)
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.synth.seed = 3  # type: ignore[misc]
    assert params.synth.world.building_height_m == (6.0, 22.0)  # lists become tuples


def test_unknown_key_names_the_key_and_the_allowed_ones():
    with pytest.raises(ConfigError) as e:
        build(Params, {"synth": {"seed": 0, "sed": 1}})
    msg = str(e.value)
    assert "synth" in msg and "'sed'" in msg and "'seed'" in msg and "'profiles'" in msg


def test_wrong_type_names_the_key():
    with pytest.raises(ConfigError, match=r"synth\.seed: expected an integer"):
        build(Params, {"synth": {"seed": "zero"}})
    with pytest.raises(ConfigError, match=r"synth\.world\.building_width_m: expected 2 values"):
        build(Params, {"synth": {"world": {"building_width_m": [1.0]}}})
    with pytest.raises(ConfigError, match=r"synth\.profiles\.x\.render_scale: expected a number"):
        build(Params, {"synth": {"profiles": {"x": {"render_scale": True}}}})


def test_set_overrides_use_dvc_exp_syntax(tmp_path):
    params = load_params(
        PARAMS, ["synth.seed=7", "synth.profiles.tiny.render_scale=0.25", "synth.world.building_gap_m=[1, 2]"]
    )
    assert params.synth.seed == 7
    assert params.synth.profiles["tiny"].render_scale == 0.25
    assert params.synth.world.building_gap_m == (1.0, 2.0)
    with pytest.raises(ConfigError, match="unknown key"):
        load_params(PARAMS, ["synth.nonsense=1"])
    with pytest.raises(ConfigError, match="expected key=value"):
        apply_override({}, "synth.seed")


def test_missing_params_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="params file not found"):
        load_params(tmp_path / "nope.yaml")


def test_unknown_profile_is_a_clear_error():
    with pytest.raises(ConfigError, match=r"unknown profile 'huge'.*defined"):
        load_params(PARAMS).synth.selected("huge")
