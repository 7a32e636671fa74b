"""Procedural textures and coats of the containers and the table, and a user's image as
a container texture.

- container textures: 6 per role ("pourer", "target"), tileable (H, W, 3) uint8 printed
  and glazed patterns, each with its coat (glossy ceramic or satin plastic);
- 3 table tops (wood, laminate, cloth, :data:`pourgen.render.assets.TABLES`) with their coats.

Each is a pure function of its index and :data:`pourgen.render.assets.ASSET_SEED`.
"""

from __future__ import annotations

import colorsys
import functools
import math
from dataclasses import dataclass

import numpy as np

from pourgen.errors import UserError
from pourgen.render.assets import TABLES, asset_rng, load_image, to_u8

TEXTURE_SIZE = 128  # container textures: about their size on screen at 400x300
TABLE_TEXTURE_SIZE = 256
ROLES = ("pourer", "target")
TEXTURES_PER_ROLE = 6
TEXTURE_STYLES = ("bands", "checker", "dots", "marble", "diagonal", "speckle")


@dataclass(frozen=True)
class Material:
    """An opaque surface: a diffuse base under a clear coat of Schlick ``f0`` (0: matt)
    and ``roughness`` (the blur of the environment it reflects, the width of its highlight)."""

    f0: float = 0.04
    roughness: float = 0.2


# Glazed ceramic (a sharp reflection) for the painted styles, satin plastic for the printed ones.
CONTAINER_MATERIALS = {"bands": Material(0.05, 0.08), "checker": Material(0.04, 0.3), "dots": Material(0.04, 0.25),
                       "marble": Material(0.05, 0.06), "diagonal": Material(0.04, 0.3),
                       "speckle": Material(0.05, 0.1)}
TABLE_MATERIALS = {"wood": Material(0.04, 0.3), "laminate": Material(0.04, 0.18), "cloth": Material(0.0, 1.0)}


def periodic_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float) -> np.ndarray:
    """Tileable 1/f^beta noise in [0, 1], shape (H, W) (filtered in Fourier space)."""
    h, w = shape
    spectrum = np.fft.fft2(rng.standard_normal(shape))
    f = np.hypot(*np.meshgrid(np.fft.fftfreq(h) * h, np.fft.fftfreq(w) * w, indexing="ij"))
    f[0, 0] = 1.0
    field = np.real(np.fft.ifft2(spectrum / f**beta))
    field -= field.min()
    return field / max(field.max(), 1e-12)


def _palette(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` RGB colours in [0, 1] with spread-out hues."""
    hue0 = rng.random()
    out = []
    for i in range(n):
        hue = (hue0 + i / n + 0.1 * rng.random()) % 1.0
        out.append(colorsys.hsv_to_rgb(hue, 0.35 + 0.5 * rng.random(), 0.45 + 0.5 * rng.random()))
    return np.array(out)


@functools.lru_cache(maxsize=32)
def container_texture(role: str, index: int) -> np.ndarray:
    """Built-in texture ``index`` (0-5) of ``role`` ("pourer" or "target"): (128, 128, 3) uint8."""
    if role not in ROLES or not 0 <= index < TEXTURES_PER_ROLE:
        raise UserError(f"no built-in {role} texture {index}: roles {ROLES}, indices 0-{TEXTURES_PER_ROLE - 1}")
    rng = asset_rng("texture", role, index)
    n = TEXTURE_SIZE
    yy, xx = np.mgrid[0:n, 0:n] / n  # [0, 1), periodic
    colours = _palette(rng, 3)
    grain = periodic_noise(rng, (n, n), 0.8)[..., None]
    style = TEXTURE_STYLES[index]
    if style == "bands":
        k = int(rng.integers(3, 7))
        band = (np.floor(yy * k * 2) % 3).astype(int)
        img = colours[band]
    elif style == "checker":
        k = int(rng.integers(3, 7)) * 2
        img = colours[((np.floor(xx * k) + np.floor(yy * k)) % 2).astype(int)]
    elif style == "dots":
        k = int(rng.integers(4, 8))
        d = np.hypot((xx * k) % 1.0 - 0.5, (yy * k) % 1.0 - 0.5)
        img = np.where((d < 0.25)[..., None], colours[1], colours[0])
    elif style == "marble":
        veins = np.sin(2 * math.pi * (3 * xx + 6 * periodic_noise(rng, (n, n), 2.0))) * 0.5 + 0.5
        img = colours[0] * (1 - veins[..., None]) + colours[2] * veins[..., None]
    elif style == "diagonal":
        k = int(rng.integers(3, 7))
        img = colours[(np.floor((xx + yy) * k * 2) % 2).astype(int)]
    else:  # speckle
        spots = periodic_noise(rng, (n, n), 0.3)
        img = np.where((spots > 0.62)[..., None], colours[1], colours[0])
        img = np.where((spots < 0.3)[..., None], colours[2], img)
    return to_u8(img * (0.85 + 0.3 * grain))


def container_material(spec: int | str) -> Material:
    """The coat of built-in texture ``spec`` (a user's texture gets a satin coat)."""
    return CONTAINER_MATERIALS[TEXTURE_STYLES[spec]] if isinstance(spec, int) else Material(0.04, 0.25)


@functools.lru_cache(maxsize=3)
def table_texture(index: int = 0) -> np.ndarray:
    """Table top ``index`` (0 wood, 1 laminate, 2 cloth), tileable, (256, 256, 3) uint8
    covering TABLE_TILE_M (0.3 m) a side."""
    if not 0 <= index < len(TABLES):
        raise UserError(f"no built-in table {index}: indices 0-{len(TABLES) - 1} ({', '.join(TABLES)})")
    rng = asset_rng("table", TABLES[index])
    n = TABLE_TEXTURE_SIZE
    yy, xx = np.mgrid[0:n, 0:n] / n
    fine = periodic_noise(rng, (n, n), 0.6)[..., None]
    if TABLES[index] == "wood":  # planks of oak: growth rings warped by grain, a seam per plank
        warp = periodic_noise(rng, (n, n), 2.2)
        plank = np.floor(yy * 3)
        rings = np.sin(2 * math.pi * (14 * yy + 3.0 * warp + 0.37 * plank)) * 0.5 + 0.5
        streaks = periodic_noise(rng, (n, n // 8), 1.0)
        streaks = np.repeat(streaks, 8, axis=1)[:, :n]
        base, dark = np.array([0.70, 0.52, 0.34]), np.array([0.47, 0.31, 0.18])
        img = base * (1 - rings[..., None] ** 3) + dark * rings[..., None] ** 3
        img = img * (0.9 + 0.15 * streaks[..., None]) * (0.92 + 0.12 * fine)
        seam = (np.abs((yy * 3) % 1.0 - 0.5) > 0.492)[..., None]
        img = np.where(seam, img * 0.55, img)
    elif TABLES[index] == "laminate":  # a lab bench: pale speckled high-pressure laminate
        speck = periodic_noise(rng, (n, n), 0.1)
        img = np.array([0.80, 0.81, 0.79]) * (0.95 + 0.08 * fine)
        img = np.where((speck > 0.8)[..., None], img * 0.7, img)
        img = np.where((speck < 0.15)[..., None], np.minimum(img * 1.08, 1.0), img)
    else:  # a woven cotton cloth: warp and weft threads, a two-colour check
        colours = 0.55 * _palette(rng, 2) + 0.45 * np.array([0.75, 0.73, 0.7])  # faded dyes
        threads = 48
        u, v = xx * threads, yy * threads
        over = (np.floor(u) + np.floor(v)) % 2  # which thread lies on top in each cell
        weave = 0.75 + 0.25 * np.where(over > 0, np.sin(math.pi * (u % 1.0)), np.sin(math.pi * (v % 1.0)))[..., None]
        check = ((np.floor(xx * 4) + np.floor(yy * 4)) % 2)[..., None]
        img = (colours[0] * (1 - check) + (0.5 * colours[0] + 0.5 * colours[1]) * check) * weave * (0.9 + 0.2 * fine)
    return to_u8(img)


def texture_image(spec: int | str, role: str) -> np.ndarray:
    """A built-in container texture by index (0-5) or a user's image by path, the latter
    area-filtered down to at most TEXTURE_SIZE pixels a side (containers are not
    mip-mapped: a large photo would alias)."""
    if isinstance(spec, int):
        return container_texture(role, spec)
    import cv2

    image = load_image(spec, f"{role} texture")
    scale = TEXTURE_SIZE / max(image.shape[:2])
    if scale < 1.0:
        size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return image
