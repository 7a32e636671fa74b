"""Procedural render assets, generated deterministically, never downloaded.

- container textures: 6 per role ("pourer", "target"), tileable (H, W, 3) uint8;
- a table texture;
- a lab-like equirectangular environment (ceiling light panels, windows, shelves, floor);
- 8 background videos with motion in them (panning walls, walking figures, swinging and
  bouncing things, flickering lights), computed frame by frame.

Every built-in asset is a pure function of its index and :data:`ASSET_SEED`, so the same
index gives the same pixels everywhere. Users pass their own images, equirectangular maps
and videos by path (:func:`load_image`, :class:`FileVideo`).
"""

from __future__ import annotations

import colorsys
import functools
import math
from pathlib import Path

import numpy as np

from pourgen.errors import UserError

ASSET_SEED = 2016
TEXTURE_SIZE = 128  # container textures: about their size on screen at 400x300
TABLE_TEXTURE_SIZE = 256
ROLES = ("pourer", "target")
TEXTURES_PER_ROLE = 6
VIDEOS = 8
VIDEO_SIZE = (256, 192)  # width, height
VIDEO_FPS = 30.0
TEXTURE_STYLES = ("bands", "checker", "dots", "marble", "diagonal", "speckle")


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


@functools.lru_cache(maxsize=1)
def table_texture() -> np.ndarray:
    """A light wood-like table top, tileable, (256, 256, 3) uint8."""
    rng = _rng("table")
    n = TABLE_TEXTURE_SIZE
    yy, xx = np.mgrid[0:n, 0:n] / n
    warp = periodic_noise(rng, (n, n), 2.2)
    rings = np.sin(2 * math.pi * (8 * yy + 2.5 * warp)) * 0.5 + 0.5
    fine = periodic_noise(rng, (n, n), 0.6)
    base = np.array([0.72, 0.58, 0.42])
    dark = np.array([0.55, 0.40, 0.27])
    img = base * (1 - rings[..., None]) + dark * rings[..., None]
    return _to_u8(img * (0.9 + 0.2 * fine[..., None]))


@functools.lru_cache(maxsize=2)
def lab_environment(width: int = 512) -> np.ndarray:
    """A lab-like equirectangular environment, (width/2, width, 3) uint8, zenith row first,
    column u = azimuth / 2pi + 0.5 (azimuth about world z from +x)."""
    rng = _rng("environment")
    h = width // 2
    theta = (np.arange(h) + 0.5) / h * math.pi
    phi = ((np.arange(width) + 0.5) / width - 0.5) * 2 * math.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    dx, dy, dz = np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)
    img = np.empty((h, width, 3))
    # Walls: pale grey-green, a dark bench band at table height, windows at some azimuths.
    img[:] = np.array([0.78, 0.80, 0.76])
    bench = (dz > -0.25) & (dz < -0.05)
    img[bench] = np.array([0.25, 0.27, 0.3])
    for centre in rng.uniform(-math.pi, math.pi, 3):
        window = (np.abs(np.angle(np.exp(1j * (ph - centre)))) < 0.35) & (dz > 0.05) & (dz < 0.45)
        img[window] = np.array([0.85, 0.93, 1.0])
    shelves = (dz > 0.5) & (dz < 0.62)
    bottles = np.floor((ph + math.pi) / (2 * math.pi) * 48).astype(int)
    bottle_rgb = _palette(rng, 48)
    img[shelves] = bottle_rgb[bottles[shelves] % 48] * 0.8
    # Ceiling: light grey with bright rectangular fluorescent panels on a plane 1.5 m up.
    up = dz > 0.62
    with np.errstate(divide="ignore", invalid="ignore"):
        px, py = 1.5 * dx / dz, 1.5 * dy / dz
    img[up] = np.array([0.88, 0.88, 0.86])
    panels = up & ((px % 1.2) < 0.3) & ((py % 0.8) < 0.55)
    img[panels] = 1.0
    # Floor: grey tiles on a plane 0.9 m below.
    down = dz < -0.25
    with np.errstate(divide="ignore", invalid="ignore"):
        fx, fy = -0.9 * dx / dz, -0.9 * dy / dz
    tiles = (np.floor(fx / 0.3) + np.floor(fy / 0.3)) % 2
    img[down] = (np.array([0.45, 0.46, 0.48]) + 0.08 * tiles[down][:, None])
    return _to_u8(img)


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


class ProceduralVideo:
    """Built-in background video ``index`` (0-7): a lab wall, panning or still, with
    figures and objects moving across it; :meth:`frame` computes frame k at 30 fps."""

    def __init__(self, index: int):
        if not 0 <= index < VIDEOS:
            raise UserError(f"no built-in background video {index}: indices 0-{VIDEOS - 1}")
        self.index = index
        rng = _rng("video", index)
        w, h = VIDEO_SIZE
        pano_w = 3 * w
        colours = _palette(rng, 4)
        noise = periodic_noise(rng, (h, pano_w), 1.6)[..., None]
        yy, xx = np.mgrid[0:h, 0:pano_w]
        wall = colours[0] * 0.5 + 0.4
        pano = np.broadcast_to(wall, (h, pano_w, 3)) * (0.8 + 0.3 * noise)
        # Shelves, cupboards and posters on the wall, at random places along the panorama.
        for _ in range(10):
            x0, y0 = rng.integers(0, pano_w), rng.integers(0, h - 20)
            bw, bh = rng.integers(15, 70), rng.integers(10, 60)
            box = ((xx - x0) % pano_w < bw) & (yy >= y0) & (yy < y0 + bh)
            pano[box] = _palette(rng, 1)[0]
        self.pano = pano
        self.pan_px_s = float(rng.choice([0.0, 12.0, -20.0, 35.0])) if index % 2 else 0.0
        self.flicker = 0.06 * float(index % 3 == 2)
        kinds = ["person", "ball", "box"]
        self.sprites = []
        for i in range(int(rng.integers(3, 7))):
            kind = kinds[(index + i) % 3]
            self.sprites.append({
                "kind": kind,
                "rgb": _palette(rng, 1)[0],
                "x0": rng.uniform(0, w), "y0": rng.uniform(0.35 * h, 0.85 * h),
                "vx": rng.uniform(-60, 60), "amp": rng.uniform(0, 25) if kind != "person" else 3.0,
                "omega": rng.uniform(1.0, 5.0), "phase": rng.uniform(0, 2 * math.pi),
                "size": rng.uniform(10, 28),
            })

    def frame(self, k: int) -> np.ndarray:
        """Frame ``k`` (any k >= 0), (192, 256, 3) uint8."""
        w, h = VIDEO_SIZE
        t = k / VIDEO_FPS
        shift = int(round(self.pan_px_s * t)) % self.pano.shape[1]
        img = np.roll(self.pano, -shift, axis=1)[:, :w].copy()
        for s in self.sprites:
            cx = (s["x0"] + s["vx"] * t) % (w + 60) - 30
            cy = s["y0"] + s["amp"] * math.sin(s["omega"] * t + s["phase"])
            r = s["size"]
            rx, ry = (0.45 * r, 1.6 * r) if s["kind"] == "person" else (r, r)
            x0, x1 = max(int(cx - rx), 0), min(int(cx + rx) + 1, w)
            y0, y1 = max(int(cy - ry), 0), min(int(cy + ry) + 1, h)
            if x0 >= x1 or y0 >= y1:
                continue
            yy, xx = np.mgrid[y0:y1, x0:x1]
            if s["kind"] == "box":
                mask = np.ones(yy.shape, bool)
            else:
                mask = ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 <= 1.0
            img[y0:y1, x0:x1][mask] = s["rgb"]
        if self.flicker:
            img = img * (1.0 + self.flicker * math.sin(2 * math.pi * 1.3 * t))
        return _to_u8(img)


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


def background_video(spec: int | str):
    """A built-in video by index (0-7) or a user's video by path."""
    return ProceduralVideo(spec) if isinstance(spec, int) else FileVideo(spec)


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


def environment_image(spec: str) -> np.ndarray:
    """The built-in "lab" environment or a user's equirectangular image by path."""
    return lab_environment() if spec == "lab" else load_image(spec, "environment map")
