"""Where render assets come from: the built-in catalogue a config names, the seed every
procedural asset derives from, and the readers of asset files.

- 8 HDR environments (CC0, from Debian's blender-data; see assets/README.md), shipped in
  ``assets/environments/`` and read here; what they light is :mod:`pourgen.render.environments`;
- 3 table tops and 6 container textures per role, procedural
  (:mod:`pourgen.render.textures`);
- 8 backdrop motions, procedural from crops of the environment maps
  (:mod:`pourgen.render.backdrop`).

Every procedural asset is a pure function of its index and :data:`ASSET_SEED`, so the
same index gives the same pixels everywhere; nothing is downloaded. Users pass their own
images, equirectangular maps and videos by path (:func:`load_image`, :func:`read_hdr`,
:class:`pourgen.render.backdrop.FileVideo`).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from pourgen.errors import UserError

ASSET_SEED = 2016
ENVIRONMENTS = ("city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset")
ENVIRONMENT_DIR = Path(__file__).resolve().parents[2] / "assets" / "environments"
TABLES = ("wood", "laminate", "cloth")


def asset_rng(*key: object) -> np.random.Generator:
    """The generator of the procedural asset named by ``key`` (a pure function of it and :data:`ASSET_SEED`)."""
    from pourgen.rng import generator

    return generator(ASSET_SEED, "asset", *key)


def to_u8(img: np.ndarray) -> np.ndarray:
    """Display values in [0, 1] (any shape) as uint8, rounded."""
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


@functools.lru_cache(maxsize=8)
def builtin_radiance(name: str) -> np.ndarray:
    """Built-in environment ``name``'s radiance (H, W, 3) float32, read once."""
    path = ENVIRONMENT_DIR / f"{name}.hdr"
    if not path.is_file():
        raise UserError(f"built-in environment {name!r} is missing ({path}): run `make assets`")
    return read_hdr(path)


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
        img = to_u8(img.astype(np.float64) / float(np.iinfo(img.dtype).max if img.dtype.kind in "ui" else 1.0))
    return np.ascontiguousarray(img[..., :3])
