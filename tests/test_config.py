"""Config loading: every kind of bad input is one line naming the key, value and what is allowed."""

from __future__ import annotations

import dataclasses

import pytest

from pourgen.config import DatasetConfig, RenderConfig, SimConfig, load_config, load_section, to_dict
from pourgen.errors import UserError


def write(tmp_path, text: str):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_file_values_and_overrides_are_typed(tmp_path):
    path = write(tmp_path, 'name = "x"\nseed = 3\nvariants = ["cup-*"]\n[sim]\npreset = "test"\nduration_s = 2\n')
    cfg = load_config(DatasetConfig, path, ["render.width=640", "sim.fps=15", "render.negative_share=0.25"])
    assert cfg.seed == 3 and cfg.variants == ("cup-*",)
    assert cfg.sim == SimConfig(preset="test", duration_s=2.0, fps=15)
    assert isinstance(cfg.sim.duration_s, float)
    assert cfg.render.width == 640 and cfg.render.negative_share == 0.25
    assert to_dict(cfg)["variants"] == ["cup-*"]


@pytest.mark.parametrize(
    "override, words",
    [
        ("sim.presett=quick", ["unknown config key", "sim.presett", "preset"]),
        ("colour=red", ["unknown config key", "colour"]),
        ("sim.fps=fast", ["sim.fps", "'fast'", "integer"]),
        ("render.width=1.5", ["render.width", "1.5", "integer"]),
        ("sim.duration_s=true", ["sim.duration_s", "number"]),
        ("render.width=8", ["render.width", "8", ">= 16"]),
        ("render.negative_share=1.5", ["render.negative_share", "1.5", "<= 1.0"]),
        ("sim.duration_s=0", ["sim.duration_s", "> 0.0"]),
        ("sim.arch=gpu", ["sim.arch", "'gpu'", "auto, cpu, cuda, vulkan"]),
        ("variants=[\"cup-plate-f60-slow\"]", ["cup-plate-f60-slow", "pourer in cup/bottle/mug"]),
        ("sim=3", ["sim", "table"]),
        ("nodot", ["section.key=value"]),
    ],
)
def test_bad_values_are_one_line_errors(override, words):
    with pytest.raises(UserError) as info:
        load_config(DatasetConfig, None, [override])
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_missing_file(tmp_path):
    with pytest.raises(UserError, match="config file not found"):
        load_config(DatasetConfig, tmp_path / "nope.toml")


def test_malformed_toml_names_the_file(tmp_path):
    path = write(tmp_path, "seed = = 3\n")
    with pytest.raises(UserError) as info:
        load_config(DatasetConfig, path)
    assert str(path) in str(info.value) and "TOML" in str(info.value)


def test_file_errors_name_the_file_and_key(tmp_path):
    path = write(tmp_path, "[render]\nheight = -1\n")
    with pytest.raises(UserError) as info:
        load_config(DatasetConfig, path)
    assert str(path) in str(info.value) and "render.height" in str(info.value)


def test_yaml_config(tmp_path):
    pytest.importorskip("yaml")
    path = tmp_path / "c.yaml"
    path.write_text("seed: 7\nrender:\n  width: 200\n")
    cfg = load_config(DatasetConfig, path)
    assert cfg.seed == 7 and cfg.render.width == 200


def test_section_overrides():
    cfg = load_section(RenderConfig, "render", ["render.height=100"])
    assert cfg.height == 100
    with pytest.raises(UserError, match="unknown config section 'sim'"):
        load_section(RenderConfig, "render", ["sim.fps=3"])


def test_configs_are_frozen():
    cfg = SimConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.fps = 3  # type: ignore[misc]


def test_shipped_scene_configs_load():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "scenes"
    configs = sorted(root.glob("*.toml"))
    assert configs, "scenes/ holds dataset configs"
    for path in configs:
        assert isinstance(load_config(DatasetConfig, path), DatasetConfig)
