"""Environment maps: an equirectangular radiance map split into its main light and the
rest, with what the renderer needs of each (irradiance harmonics, coarse sky cells, the
key light's direction, colour and spread, an auto exposure).

The built-in maps are named in :data:`pourgen.render.assets.ENVIRONMENTS`; a user's map
is given by path (.hdr linear radiance, or an 8-bit image taken as sRGB).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pourgen.render.assets import ENVIRONMENTS, builtin_radiance, read_hdr

KEY_CONE_RAD = math.radians(25.0)  # the main light: the excess radiance within this cone of its peak
SKY_CELLS = (16, 32)  # rows, columns of the coarse map of the rest: cells of 11.25 degrees
TABLE_GREY_TARGET = 0.4  # auto exposure: a grey (albedo 0.5) table facing up, fully lit, maps to this


@dataclass(frozen=True, eq=False)
class Environment:
    """An equirectangular environment split into its main light and the rest.

    ``radiance`` (H, W, 3) float32 linear, zenith row first, column u = azimuth / 2pi + 0.5
    (azimuth about z from +x): what is seen and reflected. For diffuse light the main
    light's excess radiance (over half the 99.5th percentile, within 25 degrees of where
    the most energy arrives from) is split off as the directional ``key_rgb`` (irradiance
    on a surface facing ``key_dir``), which casts the shadows; ``sh`` (9, 3) is the
    irradiance of the rest in real spherical harmonics (band factors A_l folded in,
    E(n) = sum sh_i Y_i(n)); ``sh_above`` is that of its upper hemisphere alone and
    ``sh_below_unit`` (9,) that of a lower hemisphere of radiance 1, so that things on a
    table see the table, not the ground of the map, below them (:meth:`sh_over`);
    ``sky_cells`` (16, 32, 3) the mean radiance of the rest over cells of 11.25 degrees
    (:data:`SKY_CELLS`, same layout as ``radiance``): what a direction of a container's
    baked visibility sees (:meth:`rest_radiance`).
    ``key_radiance``: the main light's mean radiance over its ``key_solid_angle_sr``;
    ``key_spread_rad``: the energy-weighted RMS angle of its light about ``key_dir`` (how
    soft its shadows are).
    ``exposure``: the linear factor at which a fully lit grey table comes out mid-grey.
    """

    name: str
    radiance: np.ndarray
    sh: np.ndarray
    sh_above: np.ndarray
    sh_below_unit: np.ndarray
    sky_cells: np.ndarray
    key_dir: np.ndarray
    key_rgb: np.ndarray
    key_radiance: np.ndarray
    key_solid_angle_sr: float
    key_spread_rad: float
    exposure: float

    def sh_over(self, below_rgb: np.ndarray) -> np.ndarray:
        """(9, 3) harmonics of this environment with its lower hemisphere replaced by a
        uniform radiance ``below_rgb`` (3,): what objects standing on a table see."""
        below = self.sh_below_unit[:, None] * np.asarray(below_rgb, np.float32)[None]
        return (self.sh_above + below).astype(np.float32)

    def rest_radiance(self, directions: np.ndarray) -> np.ndarray:
        """Radiance (N, 3) of the rest (the main light removed) towards unit ``directions``
        (N, 3) in the map's frame: ``sky_cells`` interpolated bilinearly (wrapping in azimuth)."""
        rows, cols = self.sky_cells.shape[:2]
        d = np.asarray(directions, np.float64)
        y = np.arccos(np.clip(d[:, 2], -1.0, 1.0)) / math.pi * rows - 0.5
        x = (np.arctan2(d[:, 1], d[:, 0]) / (2.0 * math.pi) + 0.5) * cols - 0.5
        y = np.clip(y, 0.0, rows - 1.0)
        y0, x0 = np.minimum(np.floor(y).astype(int), rows - 2), np.floor(x).astype(int)
        fy, fx = (y - y0)[:, None], (x - x0)[:, None]
        x0, x1 = x0 % cols, (x0 + 1) % cols
        c = self.sky_cells
        top = c[y0, x0] * (1.0 - fx) + c[y0, x1] * fx
        bottom = c[y0 + 1, x0] * (1.0 - fx) + c[y0 + 1, x1] * fx
        return top * (1.0 - fy) + bottom * fy

    def irradiance(self, normal: np.ndarray) -> np.ndarray:
        """Irradiance (3,) from the environment without its main light on a surface facing ``normal``."""
        return np.maximum(sh_basis(np.asarray(normal, float)[None])[0] @ self.sh, 0.0)


def map_directions(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (H, W, 3) of the pixel centres of an (H, W) equirectangular map and
    each pixel's solid angle (H, 1) in steradians."""
    theta = (np.arange(h) + 0.5) / h * math.pi
    phi = ((np.arange(w) + 0.5) / w - 0.5) * 2.0 * math.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)
    return d, (2.0 * math.pi / w) * (math.pi / h) * np.sin(theta)[:, None]


def sh_basis(d: np.ndarray) -> np.ndarray:
    """The 9 real spherical harmonics of bands 0-2 at unit directions (N, 3): (N, 9)."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    return np.stack([np.full_like(x, 0.282095), 0.488603 * y, 0.488603 * z, 0.488603 * x,
                     1.092548 * x * y, 1.092548 * y * z, 0.315392 * (3 * z * z - 1), 1.092548 * x * z,
                     0.546274 * (x * x - y * y)], axis=1)


SH_BAND_FACTORS = np.array([math.pi] + [2 * math.pi / 3] * 3 + [math.pi / 4] * 5)  # cosine-lobe convolution


def environment_from_radiance(name: str, radiance: np.ndarray) -> Environment:
    """Split an equirectangular radiance map (H, W, 3) into main light and the rest, and
    derive its irradiance harmonics and auto exposure (see :class:`Environment`)."""
    import cv2

    rgb = np.ascontiguousarray(radiance, dtype=np.float32)[..., :3]
    h, w = rgb.shape[:2]
    d, d_omega = map_directions(h, w)
    lum = rgb.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])
    # The main light: where the most energy arrives from within a few degrees (blurred
    # energy per pixel, wrapping in azimuth), the excess over a threshold within a cone.
    step = max(1, h // 64)
    energy = (lum * d_omega)[: h // step * step, : w // step * step]
    energy = energy.reshape(h // step, step, w // step, step).sum(axis=(1, 3))
    pad = energy.shape[1] // 4
    blurred = cv2.GaussianBlur(np.hstack([energy[:, -pad:], energy, energy[:, :pad]]), (0, 0), 2.0)[:, pad:-pad]
    i, j = np.unravel_index(int(np.argmax(blurred)), blurred.shape)
    peak = d[min(h - 1, i * step + step // 2), min(w - 1, j * step + step // 2)]
    in_cone = (d @ peak) > math.cos(KEY_CONE_RAD)
    threshold = 0.5 * float(np.percentile(lum, 99.5))
    excess_lum = np.where(in_cone, np.maximum(lum - threshold, 0.0), 0.0)
    scale = np.where(lum > 0, excess_lum / np.maximum(lum, 1e-12), 0.0)[..., None]
    excess = rgb * scale  # the main light keeps its colour
    weights = excess_lum * d_omega
    key_rgb = (excess * d_omega[..., None]).reshape(-1, 3).sum(axis=0)
    if weights.sum() > 0:
        key_dir = (d * weights[..., None]).reshape(-1, 3).sum(axis=0)
        key_dir /= np.linalg.norm(key_dir)
        key_solid_angle = float((d_omega * (excess_lum > 0)).sum())
        angle = np.arccos(np.clip(d @ key_dir, -1.0, 1.0))
        key_spread = float(np.sqrt((weights * angle**2).sum() / weights.sum()))
    else:  # a uniform map: no main light
        key_dir, key_solid_angle, key_spread = peak, 0.0, 0.0
    rest = (rgb - excess).astype(np.float32)
    weighted_basis = sh_basis(d.reshape(-1, 3)) * np.broadcast_to(d_omega, (h, w)).reshape(-1, 1)  # (N, 9)
    below = (d[..., 2] < 0).reshape(-1)
    sh = (weighted_basis.T @ rest.reshape(-1, 3)) * SH_BAND_FACTORS[:, None]
    sh_above = (weighted_basis[~below].T @ rest.reshape(-1, 3)[~below]) * SH_BAND_FACTORS[:, None]
    sh_below_unit = weighted_basis[below].sum(axis=0) * SH_BAND_FACTORS  # a lower hemisphere of radiance 1
    # The rest averaged over coarse cells (each pixel weighted by its solid angle; area
    # resampling keeps a ratio of means, so any map size works).
    rows, cols = SKY_CELLS
    omega = np.ascontiguousarray(np.broadcast_to(d_omega, (h, w)), dtype=np.float64)
    cells = cv2.resize((rest * omega[..., None]).astype(np.float64), (cols, rows), interpolation=cv2.INTER_AREA)
    cell_omega = cv2.resize(omega, (cols, rows), interpolation=cv2.INTER_AREA)
    sky_cells = cells / np.maximum(cell_omega, 1e-12)[..., None]
    up = np.array([0.0, 0.0, 1.0])
    e_up = np.maximum(sh_basis(up[None])[0] @ sh, 0.0) + key_rgb * max(float(key_dir[2]), 0.0)
    e_up_lum = float(e_up @ np.array([0.2126, 0.7152, 0.0722]))
    exposure = TABLE_GREY_TARGET * math.pi / (0.5 * e_up_lum) if e_up_lum > 0 else 1.0
    return Environment(name, rgb, sh.astype(np.float32), sh_above.astype(np.float32),
                       sh_below_unit.astype(np.float32), sky_cells.astype(np.float32), key_dir.astype(np.float32),
                       key_rgb.astype(np.float32),
                       (key_rgb / max(key_solid_angle, 1e-6)).astype(np.float32), key_solid_angle, key_spread,
                       exposure)


@functools.lru_cache(maxsize=4)
def environment(spec: str) -> Environment:
    """A built-in environment by name (:data:`~pourgen.render.assets.ENVIRONMENTS`) or a
    user's equirectangular map by path (.hdr linear radiance, or an 8-bit image taken as sRGB)."""
    if spec in ENVIRONMENTS:
        return environment_from_radiance(spec, builtin_radiance(spec))
    return environment_from_radiance(Path(spec).stem, read_hdr(spec))
