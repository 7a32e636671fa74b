"""Render assets: the environment maps of ``assets/environments/`` and procedural
textures, materials and backdrop motion, generated deterministically, never downloaded.

- 8 HDR environments (CC0, from Debian's blender-data; see assets/README.md): the light,
  reflections and backdrop of every render, split into a main light and the rest;
- container textures: 6 per role ("pourer", "target"), tileable (H, W, 3) uint8 printed
  and glazed patterns, each with its coat (glossy ceramic or satin plastic);
- 3 table tops (wood, laminate, cloth) with their coats;
- 8 backdrop motions: a slow pan of the environment, drifting light, and real imagery
  (people-sized crops of the environment maps) passing behind the scene with parallax,
  computed frame by frame.

Every procedural asset is a pure function of its index and :data:`ASSET_SEED`, so the
same index gives the same pixels everywhere. Users pass their own images, equirectangular
maps and videos by path (:func:`load_image`, :func:`environment`, :class:`FileVideo`).
"""

from __future__ import annotations

import colorsys
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pourgen.errors import UserError

ASSET_SEED = 2016
TEXTURE_SIZE = 128  # container textures: about their size on screen at 400x300
TABLE_TEXTURE_SIZE = 256
ROLES = ("pourer", "target")
TEXTURES_PER_ROLE = 6
VIDEOS = 8
VIDEO_SIZE = (256, 192)  # width, height of a backdrop overlay
VIDEO_FPS = 30.0
TEXTURE_STYLES = ("bands", "checker", "dots", "marble", "diagonal", "speckle")
TABLES = ("wood", "laminate", "cloth")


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


def _rng(*key: object) -> np.random.Generator:
    from pourgen.rng import generator

    return generator(ASSET_SEED, "asset", *key)


def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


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
    rng = _rng("texture", role, index)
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
    return _to_u8(img * (0.85 + 0.3 * grain))


def container_material(spec: int | str) -> Material:
    """The coat of built-in texture ``spec`` (a user's texture gets a satin coat)."""
    return CONTAINER_MATERIALS[TEXTURE_STYLES[spec]] if isinstance(spec, int) else Material(0.04, 0.25)


@functools.lru_cache(maxsize=3)
def table_texture(index: int = 0) -> np.ndarray:
    """Table top ``index`` (0 wood, 1 laminate, 2 cloth), tileable, (256, 256, 3) uint8
    covering TABLE_TILE_M (0.3 m) a side."""
    if not 0 <= index < len(TABLES):
        raise UserError(f"no built-in table {index}: indices 0-{len(TABLES) - 1} ({', '.join(TABLES)})")
    rng = _rng("table", TABLES[index])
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
    return _to_u8(img)


ENVIRONMENTS = ("city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset")
ENVIRONMENT_DIR = Path(__file__).resolve().parents[2] / "assets" / "environments"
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
        return np.maximum(_sh_basis(np.asarray(normal, float)[None])[0] @ self.sh, 0.0)


def _directions(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (H, W, 3) of the pixel centres of an (H, W) equirectangular map and
    each pixel's solid angle (H, 1) in steradians."""
    theta = (np.arange(h) + 0.5) / h * math.pi
    phi = ((np.arange(w) + 0.5) / w - 0.5) * 2.0 * math.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)
    return d, (2.0 * math.pi / w) * (math.pi / h) * np.sin(theta)[:, None]


def _sh_basis(d: np.ndarray) -> np.ndarray:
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
    d, d_omega = _directions(h, w)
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
    weighted_basis = _sh_basis(d.reshape(-1, 3)) * np.broadcast_to(d_omega, (h, w)).reshape(-1, 1)  # (N, 9)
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
    e_up = np.maximum(_sh_basis(up[None])[0] @ sh, 0.0) + key_rgb * max(float(key_dir[2]), 0.0)
    e_up_lum = float(e_up @ np.array([0.2126, 0.7152, 0.0722]))
    exposure = TABLE_GREY_TARGET * math.pi / (0.5 * e_up_lum) if e_up_lum > 0 else 1.0
    return Environment(name, rgb, sh.astype(np.float32), sh_above.astype(np.float32),
                       sh_below_unit.astype(np.float32), sky_cells.astype(np.float32), key_dir.astype(np.float32),
                       key_rgb.astype(np.float32),
                       (key_rgb / max(key_solid_angle, 1e-6)).astype(np.float32), key_solid_angle, key_spread,
                       exposure)


def read_hdr(path: str | Path, what: str = "environment map") -> np.ndarray:
    """Linear radiance (H, W, 3) float32 from a Radiance .hdr (or any float image OpenCV
    reads); an 8-bit image is taken as sRGB and linearised."""
    import cv2

    path = Path(path).expanduser()
    if not path.is_file():
        raise UserError(f"{what} not found: {path}")
    if path.suffix.lower() in (".hdr", ".pic", ".exr"):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None or img.ndim != 3:
            raise UserError(f"cannot read {what} {path}: not an RGB float image OpenCV reads")
        return np.ascontiguousarray(img[..., 2::-1], dtype=np.float32)
    return srgb_to_linear(load_image(path, what))


def srgb_to_linear(image: np.ndarray) -> np.ndarray:
    """An 8-bit display image as linear float32 (the renderer's gamma 2.2)."""
    return (np.asarray(image, np.float32) / 255.0) ** 2.2


@functools.lru_cache(maxsize=4)
def environment(spec: str) -> Environment:
    """A built-in environment by name (:data:`ENVIRONMENTS`) or a user's equirectangular
    map by path (.hdr linear radiance, or an 8-bit image taken as sRGB)."""
    if spec in ENVIRONMENTS:
        path = ENVIRONMENT_DIR / f"{spec}.hdr"
        if not path.is_file():
            raise UserError(f"built-in environment {spec!r} is missing ({path}): run `make assets`")
        return environment_from_radiance(spec, read_hdr(path))
    return environment_from_radiance(Path(spec).stem, read_hdr(spec))


def load_image(path: str | Path, what: str = "image") -> np.ndarray:
    """An RGB (H, W, 3) uint8 image from ``path`` (any format imageio reads)."""
    import imageio.v3 as iio

    path = Path(path).expanduser()
    if not path.is_file():
        raise UserError(f"{what} not found: {path}")
    try:
        img = np.asarray(iio.imread(path))
    except Exception as exc:  # imageio raises many types for unreadable files
        raise UserError(f"cannot read {what} {path}: {exc}") from None
    if img.ndim == 2:
        img = np.stack([img] * 3, axis=-1)
    if img.ndim != 3 or img.shape[2] < 3:
        raise UserError(f"{what} {path} is not an RGB image (shape {img.shape})")
    if img.dtype != np.uint8:
        img = _to_u8(img.astype(np.float64) / float(np.iinfo(img.dtype).max if img.dtype.kind in "ui" else 1.0))
    return np.ascontiguousarray(img[..., :3])


#: the backdrop's field of view across its width, degrees (the default lens): what fixes
#: the on-screen size and speed of things at a distance
BACKDROP_HFOV_DEG = 49.1
PASSER_DEPTHS_M = (1.8, 4.5)      # how far behind the scene things pass
PASSER_SIZE_M = ((0.45, 0.65), (1.55, 1.9))  # breadth, height: people-sized
PASSER_SPEEDS_M_S = (0.5, 1.5)    # walking
HORIZON_BAND_DEG = (-35.0, 20.0)  # the part of a map crops are cut from: about eye level
CROP_CANDIDATES = 6  # azimuths tried per crop; the busiest (most detail) is kept


@functools.lru_cache(maxsize=8)
def _map_radiance(name: str) -> np.ndarray:
    """A built-in environment's radiance (H, W, 3), read once."""
    path = ENVIRONMENT_DIR / f"{name}.hdr"
    if not path.is_file():
        raise UserError(f"built-in environment {name!r} is missing ({path}): run `make assets`")
    return read_hdr(path)


def environment_crop(name: str, azimuth_deg: float, aspect: float, size_px: tuple[int, int]) -> np.ndarray:
    """A crop of built-in environment ``name`` as a picture of real things: the band of
    HORIZON_BAND_DEG about the horizon, ``aspect`` (width / height) wide about
    ``azimuth_deg``, resampled to ``size_px`` (width, height) and turned into an albedo
    (linear, its median luminance 0.25, at most 0.9): (H, W, 3) float32."""
    import cv2

    radiance = _map_radiance(name)
    h, w = radiance.shape[:2]
    lo, hi = HORIZON_BAND_DEG
    r0, r1 = int(round((90.0 - hi) / 180.0 * h)), int(round((90.0 - lo) / 180.0 * h))
    band = r1 - r0
    width = max(2, int(round(band * aspect)))
    c0 = int(round((azimuth_deg / 360.0 % 1.0) * w)) - width // 2
    columns = np.arange(c0, c0 + width) % w  # wraps in azimuth
    crop = radiance[r0:r1][:, columns]
    crop = cv2.resize(crop, size_px, interpolation=cv2.INTER_AREA)
    lum = crop @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    return np.clip(crop * (0.25 / max(float(np.median(lum)), 1e-6)), 0.0, 0.9).astype(np.float32)


class BackdropMotion:
    """Built-in backdrop motion ``index`` (0-7): what changes behind the scene from frame
    to frame, as the paper's video of activity in the lab did.

    - :meth:`rotation_deg`: a slow pan, the environment (its light and shadows too) turning
      about the vertical, as if the table stood on a slowly turning stage;
    - :meth:`gain`: drifting light (passing clouds, a flickering lamp), a factor on the exposure;
    - :meth:`overlay`: real imagery passing behind the scene: people-sized (0.45-0.65 by
      1.55-1.9 m) crops of the shipped environment maps (their eye-level band: trees,
      walls, windows, furniture), walking past at 0.5-1.5 m/s at 1.8-4.5 m behind the
      scene, so nearer ones pass larger and faster (parallax), bobbing with their step,
      the far ones hidden by the near. An RGBA image (colour as albedo, lit in the shader
      by the scene's own environment; alpha as coverage, soft-edged as things out of
      focus are) drawn over the environment behind the scene.
    """

    def __init__(self, index: int):
        if not 0 <= index < VIDEOS:
            raise UserError(f"no built-in background video {index}: indices 0-{VIDEOS - 1}")
        self.index = index
        rng = _rng("motion", index)
        w, h = VIDEO_SIZE
        self.pan_deg_s = float(rng.choice([-3.0, -1.5, 1.0, 2.0, 4.0])) if index % 4 else 0.0
        self.gain_amplitude = float(rng.uniform(0.05, 0.2)) if index % 3 != 1 else 0.0
        self.gain_hz = float(rng.uniform(0.05, 0.4))
        self.gain_phase = float(rng.uniform(0, 2 * math.pi))
        px_per_m_at_1m = w / (2.0 * math.tan(math.radians(BACKDROP_HFOV_DEG) / 2.0))
        self.passers = []
        for _ in range(int(rng.integers(2, 5))):
            depth = float(rng.uniform(*PASSER_DEPTHS_M))
            breadth, height = float(rng.uniform(*PASSER_SIZE_M[0])), float(rng.uniform(*PASSER_SIZE_M[1]))
            scale = px_per_m_at_1m / depth  # pixels per metre at its depth
            size = (max(4, int(round(breadth * scale))), max(8, int(round(height * scale))))
            source = ENVIRONMENTS[int(rng.integers(len(ENVIRONMENTS)))]
            tries = [environment_crop(source, float(a), breadth / height, size)
                     for a in rng.uniform(0.0, 360.0, CROP_CANDIDATES)]
            picture = max(tries, key=_detail)  # things, not a patch of sky
            speed = float(rng.choice([-1.0, 1.0]) * rng.uniform(*PASSER_SPEEDS_M_S))
            self.passers.append({
                "depth_m": depth, "source": source, "sprite": _sprite(picture),
                "x0_px": float(rng.uniform(0.0, w)), "centre_y_px": float(rng.uniform(0.5, 0.62) * h),
                "speed_px_s": speed * scale, "bob_px": 0.03 * scale,  # a walker's head rises ~3 cm a step
                "step_hz": 1.8 * abs(speed) / 1.4, "phase": float(rng.uniform(0.0, 2.0 * math.pi)),
            })
        self.passers.sort(key=lambda p: -p["depth_m"])  # far first: the near hide them

    def rotation_deg(self, t_s: float) -> float:
        return self.pan_deg_s * t_s

    def gain(self, t_s: float) -> float:
        return 1.0 + self.gain_amplitude * math.sin(2 * math.pi * self.gain_hz * t_s + self.gain_phase)

    def overlay(self, k: int) -> np.ndarray:
        """What passes behind the scene in frame ``k`` (any k >= 0), (192, 256, 4) uint8 RGBA."""
        import cv2

        w, h = VIDEO_SIZE
        t = k / VIDEO_FPS
        out = np.zeros((h, w, 4), np.float32)  # premultiplied display colour, coverage
        for p in self.passers:
            sprite = p["sprite"]
            sh, sw = sprite.shape[:2]
            x = (p["x0_px"] + p["speed_px_s"] * t) % (w + sw) - sw  # its left edge, wrapping round
            y = p["centre_y_px"] - sh / 2.0 - p["bob_px"] * abs(math.sin(math.pi * p["step_hz"] * t + p["phase"]))
            x0, y0 = math.floor(x), math.floor(y)
            # the sprite shifted by its sub-pixel offset into a box one pixel larger
            shift = np.array([[1.0, 0.0, x - x0], [0.0, 1.0, y - y0]], np.float32)
            layer = cv2.warpAffine(sprite, shift, (sw + 1, sh + 1), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            a0, b0 = max(x0, 0), max(y0, 0)
            a1, b1 = min(x0 + sw + 1, w), min(y0 + sh + 1, h)
            if a0 >= a1 or b0 >= b1:
                continue
            piece = layer[b0 - y0:b1 - y0, a0 - x0:a1 - x0]
            region = out[b0:b1, a0:a1]
            region *= 1.0 - piece[..., 3:4]
            region += piece  # premultiplied "over"
        cover = out[..., 3:4]
        colour = np.where(cover > 0, out[..., :3] / np.maximum(cover, 1e-6), 0.0)
        return _to_u8(np.concatenate([colour, cover], axis=-1))


def _detail(picture: np.ndarray) -> float:
    """How much a picture shows: the mean magnitude of its luminance gradient."""
    lum = picture @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    return float(np.abs(np.diff(lum, axis=0)).mean() + np.abs(np.diff(lum, axis=1)).mean())


def _sprite(picture: np.ndarray) -> np.ndarray:
    """A passer: its picture (H, W, 3 linear albedo), shaded as a rounded body (darker
    towards its sides) inside a soft-edged outline with rounded top and bottom, blurred
    a little as things behind the focus are: RGBA float32 (H, W, 4), the colour as
    display values (sRGB, as the overlay stores it) premultiplied by the coverage."""
    import cv2

    h, w = picture.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    u = np.abs(xx - w / 2.0) / (w / 2.0)  # 0 on its axis, 1 at its sides
    r = w / 2.0
    # distance outside a stadium (a rectangle with half-discs on its ends), in pixels
    dy = np.maximum(np.abs(yy - h / 2.0) - (h / 2.0 - r), 0.0)
    outside = np.hypot(xx - w / 2.0, dy) - r
    cover = np.clip(0.5 - outside / 1.5, 0.0, 1.0)[..., None]  # a 1.5-px soft edge
    shade = (1.0 - 0.35 * u**2)[..., None]
    display = np.clip(picture * shade, 0.0, 1.0) ** (1.0 / 2.2)  # the inverse of srgb_to_linear
    rgba = np.concatenate([display * cover, cover], axis=-1).astype(np.float32)
    return cv2.GaussianBlur(rgba, (0, 0), 0.7)


class FileVideo:
    """A user's background video (any format imageio-ffmpeg reads), looped; frame k is
    taken as the video's k-th frame (played at VIDEO_FPS)."""

    def __init__(self, path: str | Path, max_frames: int = 900):
        import imageio.v3 as iio

        path = Path(path).expanduser()
        if not path.is_file():
            raise UserError(f"background video not found: {path}")
        try:
            frames = []
            for frame in iio.imiter(path):
                frames.append(np.ascontiguousarray(np.asarray(frame)[..., :3], dtype=np.uint8))
                if len(frames) >= max_frames:
                    break
        except Exception as exc:  # imageio/ffmpeg raise many types for unreadable files
            raise UserError(f"cannot read background video {path}: {exc}") from None
        if not frames:
            raise UserError(f"background video {path} has no frames")
        self.frames = frames

    def frame(self, k: int) -> np.ndarray:
        return self.frames[k % len(self.frames)]


def background_video(spec: int | str) -> BackdropMotion | FileVideo:
    """A built-in backdrop motion by index (0-7), or a user's video by path (real footage)."""
    return BackdropMotion(spec) if isinstance(spec, int) else FileVideo(spec)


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
