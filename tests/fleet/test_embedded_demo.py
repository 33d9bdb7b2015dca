"""The embedded default config is configs/demo.toml, byte for byte, and it loads."""

from __future__ import annotations

from pathlib import Path

from tugswarm.config import config_to_table, load_config
from tugswarm.launch import embedded_demo, load_launch_config

ROOT = Path(__file__).resolve().parents[2]


def test_embedded_demo_is_identical_to_configs_demo() -> None:
    assert embedded_demo().read_bytes() == (ROOT / "configs" / "demo.toml").read_bytes()


def test_embedded_demo_loads_and_is_the_default_of_launch() -> None:
    cfg, name = load_launch_config(None)
    assert name == "demo" and len(cfg.tugs) == 3
    assert config_to_table(cfg) == config_to_table(load_config(ROOT / "configs" / "demo.toml"))
