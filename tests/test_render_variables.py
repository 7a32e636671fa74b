"""Render variables: fixed values, lists, ranges and folders/globs of files from a render
config; every draw in a fixed order, so setting one variable leaves the others' values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pourgen import variants as space
from pourgen.config import DatasetConfig, RenderConfig, load_config, to_dict
from pourgen.errors import UserError
from pourgen.render.assets import ENVIRONMENTS
from pourgen.render.variables import VARIABLES, parse_spec, sample_render_variables
from pourgen.rng import generator


def draws(render: RenderConfig, n: int = 400):
    specs = render.variable_specs()
    return [sample_render_variables(generator(1, "render", "sim", k), render.viewpoints, specs)
            for k in range(n)]


def test_unset_variables_are_the_papers_space_and_every_variable_is_a_config_key():
    assert set(VARIABLES) == set(RenderConfig.variables())
    drawn = draws(RenderConfig(), 300)
    assert {v.ior for v in drawn} == set(space.IOR.values())
    assert {v.reflectivity for v in drawn} == set(space.REFLECTIVITY.values())
    assert {v.viewpoint for v in drawn} == set(range(len(space.VIEWPOINTS)))
    assert {v.highlights for v in drawn} == {True}
    assert {v.environment for v in drawn} == set(ENVIRONMENTS)  # unset: drawn from the built-in maps
    assert {v.table for v in drawn} == {0, 1, 2}
    assert all(0.0 <= v.environment_rotation_deg <= 360.0 and abs(v.exposure_ev) <= 0.7 for v in drawn)
    paper = draws(RenderConfig(viewpoints="paper"), 100)
    assert {v.viewpoint for v in paper} == set(space.PAPER_VIEWPOINTS)
    # the paper's camera: level with the target (the 12 degree pitch), and its complement
    level = draws(RenderConfig(viewpoints="level"), 300)
    high = draws(RenderConfig(viewpoints="high"), 300)
    assert {space.VIEWPOINTS[v.viewpoint].pitch_deg for v in level} == {12.0}
    assert {space.VIEWPOINTS[v.viewpoint].pitch_deg for v in high} == {35.0}
    assert len({v.viewpoint for v in level}) == len({v.viewpoint for v in high}) == 24


def test_fixed_list_and_range_values_and_the_others_unchanged():
    base = draws(RenderConfig(), 200)
    fixed = draws(RenderConfig(ior=1.5), 200)
    listed = draws(RenderConfig(ior=(1.0, "water"), viewpoint=(3, 7)), 200)
    ranged = draws(RenderConfig(ior="1.0..1.6", viewpoint="10..12", hfov_deg="30..40"), 2000)
    assert {v.ior for v in fixed} == {1.5}
    assert {v.ior for v in listed} == {1.0, 1.33} and {v.viewpoint for v in listed} == {3, 7}
    iors = np.array([v.ior for v in ranged])
    assert iors.min() >= 1.0 and iors.max() <= 1.6
    # uniform: each sixth of the range holds about a sixth of the draws (2000 draws: +-4 sigma)
    counts = np.histogram(iors, bins=6, range=(1.0, 1.6))[0]
    assert np.all(np.abs(counts - 2000 / 6) < 4 * np.sqrt(2000 / 6)), counts
    assert {v.viewpoint for v in ranged} == {10, 11, 12}, "integer ranges include both ends"
    hfov = np.array([v.hfov_deg for v in ranged])
    assert hfov.min() >= 30 and hfov.max() <= 40
    for a, b in zip(base, fixed):
        assert dataclasses.replace(b, ior=a.ior) == a, "fixing ior leaves the other draws as they were"
    for a, b in zip(base, listed):
        assert dataclasses.replace(b, ior=a.ior, viewpoint=a.viewpoint) == a


def test_image_sources_from_folders_and_globs(tmp_path):
    import cv2

    folder = tmp_path / "textures"
    folder.mkdir()
    for name in ("b.png", "a.png", "c.jpg"):
        cv2.imwrite(str(folder / name), np.full((8, 8, 3), 100, np.uint8))
    from_folder = draws(RenderConfig(pourer_texture=str(folder)), 200)
    assert {v.pourer_texture for v in from_folder} == {str(p.resolve()) for p in folder.iterdir()}
    from_glob = RenderConfig(target_texture=str(folder / "*.png"))
    assert from_glob.variable_specs() == {"target_texture": {"choices": [str(folder / "a.png"),
                                                                          str(folder / "b.png")]}}
    mixed = draws(RenderConfig(pourer_texture=(0, str(folder / "c.jpg"))), 100)
    assert {v.pourer_texture for v in mixed} == {0, str(folder / "c.jpg")}


def test_relative_files_in_a_config_file_are_relative_to_it(tmp_path, monkeypatch):
    import cv2

    (tmp_path / "clips").mkdir()
    cv2.imwrite(str(tmp_path / "clips" / "env.png"), np.full((8, 16, 3), 200, np.uint8))
    config = tmp_path / "scene.toml"
    config.write_text('variants = ["cup-bowl-f60-slow"]\n[render]\nenvironment = "clips/*.png"\n'
                      'ior = "1.1..1.2"\n[sim]\nfrom = "../elsewhere"\n')
    monkeypatch.chdir("/")
    cfg = load_config(DatasetConfig, config, ["render.highlights=false", "render.reflectivity=[0.0, 0.5]"])
    assert cfg.render.environment == str(tmp_path / "clips" / "*.png")
    assert cfg.sim.from_dataset == str(tmp_path.parent / "elsewhere")
    assert cfg.render.variable_specs() == {
        "environment": {"choices": [str(tmp_path / "clips" / "env.png")]}, "ior": {"range": [1.1, 1.2]},
        "highlights": {"fixed": False}, "reflectivity": {"choices": [0.0, 0.5]}}
    monkeypatch.chdir(tmp_path)  # a --set path is relative to the current folder, and kept whole
    here = load_config(DatasetConfig, None, ["render.pourer_texture=clips/env.png"])
    assert here.render.pourer_texture == str(tmp_path / "clips" / "env.png")
    again = load_config(DatasetConfig, None, [])
    assert to_dict(again)["render"]["ior"] is None and to_dict(again)["sim"]["from"] == ""


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("ior", "honey", ["render.ior", "'honey'", "water (1.33)"]),
        ("ior", 5.0, ["render.ior", "[1.0, 3.0]"]),
        ("ior", "1.6..1.0", ["render.ior", "low end"]),
        ("viewpoint", 48, ["render.viewpoint", "0-47"]),
        ("viewpoint", "0.5..2", ["render.viewpoint", "integers"]),
        ("highlights", "0..1", ["render.highlights", "numeric"]),
        ("highlights", [], ["render.highlights", "at least one"]),
        ("pourer_texture", "/no/such/*.png", ["render.pourer_texture", "no files"]),
        ("background_video", "/no/such.mp4", ["render.background_video", "no such file"]),
        ("environment", "moon", ["render.environment", "city"]),
    ],
)
def test_bad_values_name_the_key_in_one_line(name, value, words):
    with pytest.raises(UserError) as info:
        parse_spec(name, value)
    assert all(w in str(info.value) for w in words) and "\n" not in str(info.value), str(info.value)
    with pytest.raises(UserError):
        RenderConfig(**{name: value})
