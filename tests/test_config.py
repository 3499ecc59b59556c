"""The run configuration: defaults round-trip, unknown keys and bad values are rejected with the
dotted field named."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from vinespray.config import (
    RunConfig,
    config_from_mapping,
    config_to_yaml,
    load_config,
    paper_config,
)
from vinespray.errors import ConfigError


def test_defaults_round_trip_through_yaml() -> None:
    cfg = RunConfig()
    again = config_from_mapping(yaml.safe_load(config_to_yaml(cfg)))
    assert again == cfg
    assert math.isinf(again.mpc.x_max[0])


def test_paper_preset_is_ten_hertz_without_feedback() -> None:
    cfg = config_from_mapping({"preset": "paper"})
    assert cfg == paper_config()
    assert cfg.controller.control_rate == 10.0
    assert cfg.controller.plan_feedback == 0.0
    assert cfg.mpc.w_accel == (80.0, 8.0, 8.0)


def test_partial_sections_keep_other_defaults() -> None:
    cfg = config_from_mapping({"mpc": {"horizon": 60}, "sim": {"plant": "kinematic"}})
    assert cfg.mpc.horizon == 60
    assert cfg.mpc.dt == RunConfig().mpc.dt
    assert cfg.sim.plant == "kinematic"


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"mpcc": {}}, "mpcc: unknown key"),
        ({"mpc": {"horizn": 3}}, "mpc.horizn: unknown key"),
        ({"mpc": {"horizon": "x"}}, "mpc.horizon = 'x'"),
        ({"mpc": {"horizon": True}}, "mpc.horizon = True"),
        ({"mpc": {"w_accel": [1, 2]}}, "mpc.w_accel"),
        ({"sim": {"plant": "quantum"}}, "sim.plant = 'quantum'"),
        ({"controller": {"safety": {"feedback_timeout": -1}}}, "feedback_timeout"),
        ({"reference": {"speed": float("nan")}}, "reference.speed"),
        ({"preset": "fast"}, "preset = 'fast'"),
        ([1, 2], "expected a mapping"),
    ],
)
def test_bad_values_name_the_field(data: object, needle: str) -> None:
    with pytest.raises(ConfigError) as exc:
        config_from_mapping(data)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_load_config_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("mpc: {horizon: [\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad\.yaml: line 2, column 1: invalid YAML"):
        load_config(bad)
    with pytest.raises(ConfigError, match=r"missing\.yaml: no such configuration file"):
        load_config(tmp_path / "missing.yaml")
    good = tmp_path / "good.yaml"
    good.write_text("sim:\n  plant: kinematic\n", encoding="utf-8")
    assert load_config(good).sim.plant == "kinematic"


_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),
    st.text(max_size=5),
    st.lists(st.floats(), max_size=7),
)
_sections = st.sampled_from(
    ["mpc", "sim", "controller", "tsc", "reference", "robot", "nozzle", "deposition", "other"]
)
_keys = st.sampled_from(
    [
        "horizon",
        "dt",
        "plant",
        "speed",
        "w_accel",
        "x_min",
        "seed",
        "control_rate",
        "safety",
        "flow_l_per_min",
        "zzz",
    ]
)


@settings(max_examples=200, deadline=None)
@given(
    st.dictionaries(
        _sections, st.one_of(_leaf, st.dictionaries(_keys, _leaf, max_size=4)), max_size=4
    )
)
def test_fuzzed_configs_raise_only_config_error(data: dict[str, object]) -> None:
    try:
        cfg = config_from_mapping(data)
    except ConfigError as exc:
        assert str(exc)
    else:
        assert isinstance(cfg, RunConfig)


def test_reference_defaults_follow_the_configured_nozzle() -> None:
    from vinespray.config import default_reference, paper_reference
    from vinespray.spray.nozzle import NozzleConfig

    wide = NozzleConfig(spray_angle_deg=80.0)
    cfg = config_from_mapping({"nozzle": {"spray_angle_deg": 80.0}})
    assert cfg.reference == RunConfig(nozzle=wide).reference  # auto fields derived for it
    assert cfg.reference_settings == default_reference(wide)  # ... and kept auto
    assert cfg.reference != RunConfig().reference
    # a field given explicitly wins over the derived one
    cfg = config_from_mapping({"nozzle": {"spray_angle_deg": 80.0}, "reference": {"speed": 0.2}})
    assert cfg.reference.speed == 0.2
    assert cfg.reference.spray_width == RunConfig(nozzle=wide).reference.spray_width
    paper = config_from_mapping({"preset": "paper", "nozzle": {"spray_angle_deg": 80.0}})
    assert paper.reference_settings == paper_reference(wide)
