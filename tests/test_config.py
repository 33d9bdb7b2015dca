"""The configuration: every shipped file loads, and every kind of mistake names its file and key."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from tugswarm.config import ConfigError, apply_overrides, config_to_table, load_config, parse_config

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.toml"))
DEMO = Path(__file__).resolve().parents[1] / "configs" / "demo.toml"


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_every_shipped_config_loads(path: Path) -> None:
    cfg = load_config(path)
    assert cfg.source == str(path)


def _demo() -> dict:
    return tomllib.loads(DEMO.read_text())


def _error(raw: dict) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        parse_config(raw, "fleet.toml")
    return info.value


def test_demo_resolves_sitl_addresses_from_the_port_formula() -> None:
    cfg = load_config(DEMO)
    assert [t.mavlink for t in cfg.tugs] == ["udpout:127.0.0.1:14600", "udpout:127.0.0.1:14610", "udpout:127.0.0.1:14620"]
    assert cfg.barge_mavlink == "udpout:127.0.0.1:14630"


def test_unknown_key_is_named_with_its_path() -> None:
    raw = _demo()
    raw["tugs"][1]["sysidd"] = 4
    err = _error(raw)
    assert err.key_path == "tugs[1].sysidd"
    assert "unknown key" in str(err) and "fleet.toml" in str(err)


def test_wrong_type_is_named() -> None:
    raw = _demo()
    raw["tugs"][2]["sysid"] = "three"
    assert _error(raw).key_path == "tugs[2].sysid"


def test_missing_required_key_is_named() -> None:
    raw = _demo()
    del raw["field"]["ds"]
    err = _error(raw)
    assert err.key_path == "field.ds" and "missing" in err.reason


def test_section_validation_is_relabelled_with_the_key_path() -> None:
    raw = _demo()
    raw["field"]["kappa"] = 0.5
    assert _error(raw).key_path == "field.kappa"


def test_duplicate_ids_and_sysids_are_rejected() -> None:
    raw = _demo()
    raw["tugs"][2]["id"] = "tug1"
    assert _error(raw).key_path == "tugs[2].id"
    raw = _demo()
    raw["tugs"][2]["sysid"] = 1
    assert _error(raw).key_path == "tugs[2].sysid"


def test_a_tug_starting_outside_the_workspace_is_rejected() -> None:
    raw = _demo()
    raw["tugs"][0]["start_xy_m"] = [50.0, 0.0]
    assert _error(raw).key_path == "tugs[0].start_xy_m"


def test_tug_defaults_fill_missing_keys() -> None:
    raw = _demo()
    raw["tug_defaults"] = {"start_yaw_deg": 45.0}
    del raw["tugs"][0]["start_yaw_deg"]
    cfg = parse_config(raw, "fleet.toml")
    assert cfg.tugs[0].start_yaw_deg == 45.0
    assert cfg.tugs[1].start_yaw_deg == 30.0


def test_unreadable_and_malformed_files_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="missing.toml"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[fleet\nname = 1")
    with pytest.raises(ConfigError, match="bad.toml.*not valid TOML"):
        load_config(bad)


def test_overrides_and_round_trip() -> None:
    cfg = load_config(DEMO)
    changed = apply_overrides(cfg, ["field.k=0.3", "controller.law='paper'", "controller.law_options={}"])
    assert changed.field.k == 0.3 and cfg.field.k != 0.3
    assert parse_config(config_to_table(cfg), cfg.source) == cfg
    with pytest.raises(ConfigError, match="field.k"):
        apply_overrides(cfg, ["field.k=-1"])


def _with_law_options(**options: object) -> dict:
    raw = _demo()
    raw["controller"]["law"] = "capture"
    raw["controller"]["law_options"] = dict(options)
    return raw


def test_law_options_are_converted_and_build_the_law_everywhere() -> None:
    from tugswarm.core.law_capture import CaptureLaw
    from tugswarm.core.node import TugCore

    cfg = parse_config(_with_law_options(corner_steer=False, gain_per_s=2, vertex_gain=0.5), "fleet.toml")
    assert cfg.controller.law_options == {"corner_steer": False, "gain_per_s": 2.0, "vertex_gain": 0.5}
    assert isinstance(cfg.controller.law_options["gain_per_s"], float)  # an integer in TOML, the law's float
    law = TugCore(cfg, "tug2").law
    assert isinstance(law, CaptureLaw) and law.corner_steer is False and law.gain_per_s == 2.0
    assert law.vertex_gain == 0.5 and law.own_index == 1  # the tug's identity still comes from its index
    assert TugCore(load_config(DEMO), "tug2").law.gain_per_s == CaptureLaw().gain_per_s  # absent: the defaults


def test_law_options_survive_the_resolved_config_and_overrides() -> None:
    import tomli_w

    cfg = parse_config(_with_law_options(corner_steer=False), "fleet.toml")
    text = tomli_w.dumps(config_to_table(cfg))
    assert "[controller.law_options]" in text and "corner_steer = false" in text
    assert parse_config(tomllib.loads(text), "fleet.toml") == cfg
    changed = apply_overrides(cfg, ["controller.law_options.lane_factor=1.5"])
    assert changed.controller.law_options == {"corner_steer": False, "lane_factor": 1.5}
    cleared = apply_overrides(cfg, ["controller.law='paper'", "controller.law_options={}"])
    assert cleared.controller.law == "paper" and cleared.controller.law_options == {}


@pytest.mark.parametrize(("options", "key", "reason"), [
    ({"corner_stear": False}, "controller.law_options.corner_stear", "no such option"),
    ({"own_index": 1}, "controller.law_options.own_index", "no such option"),  # per tug, from its index
    ({"name": "x"}, "controller.law_options.name", "no such option"),
    ({"corner_steer": 1}, "controller.law_options.corner_steer", "true or false"),
    ({"passes": 2.5}, "controller.law_options.passes", "integer"),
    ({"gain_per_s": "fast"}, "controller.law_options.gain_per_s", "number"),
    ({"gain_per_s": -1.0}, "controller.law_options.gain_per_s", "> 0"),  # the law's own validation
    ({"lane_factor": 0.5}, "controller.law_options.lane_factor", ">= 1"),
    ({"sweep_by_parity": [True]}, "controller.law_options.sweep_by_parity", "true or false"),
])
def test_bad_law_options_name_the_key_and_the_file(options: dict, key: str, reason: str) -> None:
    err = _error(_with_law_options(**options))
    assert err.key_path == key and err.file == "fleet.toml" and reason in err.reason, str(err)


def test_law_options_must_be_a_table_and_belong_to_the_law() -> None:
    raw = _with_law_options()
    raw["controller"]["law_options"] = "corner_steer=false"
    assert _error(raw).key_path == "controller.law_options"
    raw = _with_law_options(corner_steer=False)
    raw["controller"]["law"] = "paper"  # the paper law has no corner turn
    err = _error(raw)
    assert err.key_path == "controller.law_options.corner_steer" and "'paper'" in err.reason
    raw["controller"]["law_options"] = {"speed_limit_mps": 0.2}
    assert parse_config(raw, "fleet.toml").controller.law_options == {"speed_limit_mps": 0.2}


def test_a_bad_law_option_in_a_file_is_named_before_anything_starts(tmp_path: Path) -> None:
    text = DEMO.read_text()
    assert text.count("\ncorner_steer = false\n") == 1  # the demo's own option, misspelt
    text = text.replace("\ncorner_steer = false\n", "\ncorner_stear = false\n")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(bad)
    assert str(info.value).startswith(f"{bad}: controller.law_options.corner_stear: ")
