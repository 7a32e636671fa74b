"""Backdrop motion and background videos: what changes behind the scene from frame to frame.

8 built-in motions: a slow pan of the environment, drifting light, and real imagery
(people-sized crops of the environment maps) passing behind the scene with parallax,
computed frame by frame, each a pure function of its index and
:data:`pourgen.render.assets.ASSET_SEED`; or a user's video by path (:class:`FileVideo`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pourgen.errors import UserError
from pourgen.render.assets import ENVIRONMENTS, asset_rng, builtin_radiance, to_u8

VIDEOS = 8
VIDEO_SIZE = (256, 192)  # width, height of a backdrop overlay
VIDEO_FPS = 30.0
#: the backdrop's field of view across its width, degrees (the default lens): what fixes
#: the on-screen size and speed of things at a distance
BACKDROP_HFOV_DEG = 49.1
PASSER_DEPTHS_M = (1.8, 4.5)      # how far behind the scene things pass
PASSER_SIZE_M = ((0.45, 0.65), (1.55, 1.9))  # breadth, height: people-sized
PASSER_SPEEDS_M_S = (0.5, 1.5)    # walking
HORIZON_BAND_DEG = (-35.0, 20.0)  # the part of a map crops are cut from: about eye level
CROP_CANDIDATES = 6  # azimuths tried per crop; the busiest (most detail) is kept


def environment_crop(name: str, azimuth_deg: float, aspect: float, size_px: tuple[int, int]) -> np.ndarray:
    """A crop of built-in environment ``name`` as a picture of real things: the band of
    HORIZON_BAND_DEG about the horizon, ``aspect`` (width / height) wide about
    ``azimuth_deg``, resampled to ``size_px`` (width, height) and turned into an albedo
    (linear, its median luminance 0.25, at most 0.9): (H, W, 3) float32."""
    import cv2

    radiance = builtin_radiance(name)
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
        rng = asset_rng("motion", index)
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
        return to_u8(np.concatenate([colour, cover], axis=-1))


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

