"""bench/bench_pathtrace.py without Mitsuba (a fresh `make setup`): skipped in one line with
the runner's SKIP code, so `make bench` passes and the old path-tracer figures stay marked
as not remeasured."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))
from results_io import SKIP  # noqa: E402


@pytest.mark.skipif(importlib.util.find_spec("mitsuba") is not None, reason="Mitsuba is installed here")
def test_without_mitsuba_the_program_skips_in_one_line(tmp_path):
    results = tmp_path / "results.json"
    proc = subprocess.run([sys.executable, str(BENCH / "bench_pathtrace.py"), "--results", str(results)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == SKIP, proc.stderr
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    assert lines == ["bench_pathtrace.py: skipped: Mitsuba 3 is not installed (make pathtrace installs it)"]
    assert not results.exists()  # nothing measured, nothing written


def test_the_reference_medium_has_our_coefficients_in_metres():
    """Mitsuba's homogeneous medium inside the liquid: sigma_t = sigma_a + sigma_s' and
    albedo sigma_s' / sigma_t per channel, 1/m (its RGB value over [0, 1] times scale)."""
    import numpy as np
    from bench_pathtrace import liquid_optics, medium_dict

    from pourgen.liquids import LIQUIDS

    assert medium_dict(liquid_optics("water")) is None  # the clear water this check began with
    for name in ("apple_juice", "coffee", "milk"):
        optics, liquid = liquid_optics(name), LIQUIDS[name]
        assert (optics.ior, optics.absorption_per_m, optics.scattering_per_m) == \
            (liquid.ior, liquid.absorption_per_m, liquid.scattering_per_m)
        medium = medium_dict(optics)
        sigma_t = np.array(liquid.absorption_per_m) + np.array(liquid.scattering_per_m)
        np.testing.assert_allclose(np.array(medium["sigma_t"]["value"]) * medium["scale"], sigma_t)
        assert max(medium["sigma_t"]["value"]) == 1.0
        np.testing.assert_allclose(np.array(medium["albedo"]["value"]) * sigma_t, liquid.scattering_per_m)
    assert liquid_optics("milk").turbid and not liquid_optics("coffee").turbid


def test_the_traced_box_holds_the_liquid_and_stays_in_the_image():
    import numpy as np
    from bench_pathtrace import liquid_crop

    mask = np.zeros((30, 40), bool)
    mask[2:10, 20:25] = True
    assert liquid_crop(mask, 4) == (16, 0, 13, 14)
    mask[:] = False
    mask[25:30, 36:40] = True
    x, y, w, h = liquid_crop(mask, 8)
    assert (x, y, x + w, y + h) == (28, 17, 40, 30)


def test_the_references_texture_coordinates_interpolate_to_our_wrap():
    """A disc fanned about the axis (a bowl's floor) and a ring across the seam: at every
    face's centroid the interpolated u is our shader's atan2(y, x) / 2pi (mod 1) within
    the face's own angular width, and no face runs u back through the texture."""
    import math

    import numpy as np
    from bench_pathtrace import cylindrical_uv

    n = 32
    angles = np.arange(n) * 2 * math.pi / n
    ring = np.stack([np.cos(angles), np.sin(angles), np.full(n, 0.01)], axis=1) * [0.05, 0.05, 1.0]
    vertices = np.vstack([[[0.0, 0.0, 0.01]], ring])
    faces = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    v, f, uv = cylindrical_uv(vertices, faces)
    centroid_uv = uv[f].mean(axis=1)
    centroid = v[f].mean(axis=1)
    want = np.arctan2(centroid[:, 1], centroid[:, 0]) / (2 * math.pi)
    off = (centroid_uv[:, 0] - want + 0.5) % 1.0 - 0.5
    assert np.abs(off).max() < 0.5 / n
    assert (np.ptp(uv[f][..., 0], axis=1) < 1.5 / n).all()  # one face's own width, never the texture
    assert np.allclose(centroid_uv[:, 1], 0.01)  # v: the height


def test_the_references_liquid_lies_against_the_walls_it_nearly_touches():
    """A vertex 1 mm above a floor goes just under it; one 5 mm above stays; one already
    inside stays."""
    import numpy as np
    import trimesh
    from bench_pathtrace import CONTACT_DEPTH_M, touching_walls

    from pourgen.render.meshes import mesh_from_arrays

    floor = trimesh.creation.box(extents=(0.2, 0.2, 0.01))  # top face at z = 0.005
    liquid = mesh_from_arrays(np.array([[0.0, 0.0, 0.006], [0.01, 0.0, 0.010], [0.0, 0.01, 0.0]]),
                              np.array([[0, 1, 2]]), closed=False)
    moved = touching_walls(liquid, [floor]).vertices
    assert np.isclose(moved[0, 2], 0.005 - CONTACT_DEPTH_M, atol=1e-6)
    assert np.allclose(moved[1:], liquid.vertices[1:])
