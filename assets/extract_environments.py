"""Re-extract the environment maps of assets/environments/ from Debian's blender-data package.

    python assets/extract_environments.py            # apt-get download blender-data, convert
    python assets/extract_environments.py --deb blender-data_3.4.1+dfsg-2_all.deb
    python assets/extract_environments.py --check    # convert and compare with the committed files

The package ships eight CC0 HDRI Haven maps (usr/share/blender/datafiles/studiolights/world/,
1024 x 512 equirectangular, DWAB-compressed OpenEXR, which the renderer's libraries cannot
decode). Each is decoded with the ``openexr`` package (``pip install 'pourgen[assets]'``) and
written once as Radiance RGBE (.hdr, linear radiance, the format OpenCV reads), unchanged
otherwise: same size, same orientation (zenith row first, azimuth running with the column).
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

PACKAGE = "blender-data"
WORLD_DIR = "usr/share/blender/datafiles/studiolights/world"
NAMES = ("city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset")
OUT_DIR = Path(__file__).resolve().parent / "environments"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def download_deb(folder: Path) -> Path:
    """``apt-get download blender-data`` into ``folder``; the .deb's path."""
    subprocess.run(["apt-get", "download", PACKAGE], cwd=folder, check=True)
    (deb,) = sorted(folder.glob(f"{PACKAGE}_*.deb"))
    return deb


def extract_world(deb: Path, folder: Path) -> Path:
    """The package's world/ folder of .exr files, unpacked under ``folder``."""
    with subprocess.Popen(["dpkg-deb", "--fsys-tarfile", str(deb)], stdout=subprocess.PIPE) as tar_stream:
        subprocess.run(["tar", "-x", "-C", str(folder), f"./{WORLD_DIR}/"], stdin=tar_stream.stdout, check=True)
    if tar_stream.returncode:
        raise SystemExit(f"dpkg-deb could not read {deb}")
    return folder / WORLD_DIR


def exr_to_rgb(path: Path) -> np.ndarray:
    """Linear RGB radiance of an OpenEXR file, (H, W, 3) float32, top row first."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        channels = f.channels()
        if "RGB" in channels:
            rgb = channels["RGB"].pixels
        else:
            rgb = np.stack([channels[c].pixels for c in "RGB"], axis=-1)
    return np.ascontiguousarray(rgb[..., :3], dtype=np.float32)


def write_hdr(path: Path, rgb: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise SystemExit(f"cannot write {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--deb", type=Path, help="a downloaded blender-data .deb (default: apt-get download)")
    parser.add_argument("--check", action="store_true", help="compare with the committed files, write nothing")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        deb = args.deb.resolve() if args.deb else download_deb(tmp)
        world = extract_world(deb, tmp)
        out = tmp / "out" if args.check else OUT_DIR
        out.mkdir(parents=True, exist_ok=True)
        print(f"{deb.name}")
        differ = []
        for name in NAMES:
            source = world / f"{name}.exr"
            target = out / f"{name}.hdr"
            write_hdr(target, exr_to_rgb(source))
            print(f"  {name}.exr  sha256 {_sha256(source)}  ->  {name}.hdr  sha256 {_sha256(target)}")
            if args.check and target.read_bytes() != (OUT_DIR / target.name).read_bytes():
                differ.append(target.name)
        licence = (world / "license.txt").read_text().strip()
        print(f"  license.txt: {licence!r}")
    if differ:
        sys.exit(f"differ from the committed files: {', '.join(differ)}")


if __name__ == "__main__":
    main()
