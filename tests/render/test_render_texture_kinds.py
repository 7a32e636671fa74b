"""Texture and surface kinds are explicit: every kind has its storage policy and its
shader, and a misspelt kind is an error rather than a new texture or program."""

from __future__ import annotations

import numpy as np
import pytest

from pourgen.render import shaders
from pourgen.render.gpu import TEXTURE_POLICY, Texture, texture_bytes
from pourgen.render.shaders import Surface


def test_every_texture_kind_has_a_policy():
    assert set(TEXTURE_POLICY) == set(Texture)
    assert all(p.channels in (3, 4) for p in TEXTURE_POLICY.values())


def test_albedo_textures_are_stored_rgba_and_video_frames_as_they_are():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    rgba = np.dstack([rgb, np.full((2, 3), 7, np.uint8)])
    for kind in (Texture.TABLE, Texture.CONTAINER, Texture.PLAIN_LIQUID):
        stored = texture_bytes(kind, rgba)  # the alpha of an albedo is dropped, then opaque
        assert stored.shape == (2, 3, 4) and np.array_equal(stored[..., :3], rgb) and np.all(stored[..., 3] == 255)
    assert np.array_equal(texture_bytes(Texture.BACKDROP, rgba), rgb)
    assert np.array_equal(texture_bytes(Texture.OVERLAY, rgba), rgba)  # coverage kept


def test_a_string_is_no_texture_kind(renderer):
    with pytest.raises(KeyError):
        renderer.set_texture("tabel", np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(KeyError):
        texture_bytes("table", np.zeros((2, 2, 3), np.uint8))


def test_textures_are_named_by_kind_and_container(renderer):
    renderer.set_texture(Texture.CONTAINER, np.zeros((4, 4, 3), np.uint8), "cup-a")
    renderer.set_texture(Texture.CONTAINER, np.zeros((8, 4, 3), np.uint8), "cup-b")
    a, b = renderer.textures.get(Texture.CONTAINER, "cup-a"), renderer.textures.get(Texture.CONTAINER, "cup-b")
    assert a is not b and a.size == (4, 4) and b.size == (4, 8)
    assert a.repeat_x and a.repeat_y
    with pytest.raises(KeyError):
        renderer.textures.get(Texture.CONTAINER, "cup-c")
    renderer.set_texture(Texture.BACKDROP, np.zeros((6, 6, 3), np.uint8))
    assert not renderer.textures.get(Texture.BACKDROP).repeat_x  # a picture is not tiled
    table = np.full((4, 4, 3), 90, np.uint8)
    renderer.set_texture(Texture.TABLE, table)
    first = renderer.textures.get(Texture.TABLE)
    renderer.set_texture(Texture.TABLE, table.copy())  # the same image keeps its mip-maps
    assert renderer.textures.get(Texture.TABLE) is first
    renderer.set_texture(Texture.TABLE, np.full((8, 8, 3), 90, np.uint8))
    assert renderer.textures.get(Texture.TABLE).size == (8, 8)


def test_every_surface_kind_has_its_own_shader():
    sources = {surface: shaders.opaque_fs(surface) for surface in Surface}
    for surface, source in sources.items():
        assert f"#define SURFACE_{surface.name}\n" in source
        assert f"defined(SURFACE_{surface.name})" in shaders._OPAQUE_FS  # the template has a branch for it
    assert shaders.opaque_vs(Surface.CONTAINER) == shaders.CONTAINER_VS
    assert {shaders.opaque_vs(s) for s in Surface if s is not Surface.CONTAINER} == {shaders.MESH_VS}
    with pytest.raises(TypeError):
        shaders.opaque_fs("container")
