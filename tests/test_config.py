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
    changed = apply_overrides(cfg, ["field.k=0.3", "controller.law='paper'"])
    assert changed.field.k == 0.3 and cfg.field.k != 0.3
    assert parse_config(config_to_table(cfg), cfg.source) == cfg
    with pytest.raises(ConfigError, match="field.k"):
        apply_overrides(cfg, ["field.k=-1"])
