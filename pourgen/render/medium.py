"""Optics of a coloured or turbid liquid, in plain numpy (the shader evaluates the same).

The liquid shader sees, per pixel, the path of the refracted ray through the liquid: from
the front surface to the back surface (or to the container behind, whichever is nearer),
``path_m`` metres. Along it light is attenuated by Beer-Lambert,

    T = exp(-(sigma_a + sigma_s') path_m)           (per RGB channel)

and what the liquid takes out of the transmitted light is replaced by light scattered
towards the eye from inside it: the liquid's diffuse reflectance R_d lit by the
environment's irradiance E at the surface (its main light included),

    L = T L_behind + (1 - T) R_d E / pi,

under the surface's Fresnel reflection. Where the liquid lies in a container (its back
surface against the wall or floor behind), E is what that wall receives (the container's
own walls in the way of the sky and the key light) where that is less than the open
sky's: the shader reads it from the opaque pass. R_d is the total diffuse reflectance of a
semi-infinite medium of this albedo alpha' = sigma_s' / (sigma_a + sigma_s') in the
diffusion (dipole) approximation of Jensen et al., "A Practical Model for Subsurface
Light Transport" (SIGGRAPH 2001, eq. in section 3.3), with the internal reflection of a
boundary of index ``ior``. Why this model: it has the right limits with one extra
evaluation of the irradiance per pixel (no texture reads, so a turbid liquid costs what
a clear one does): a clear liquid (sigma = 0) is unchanged; a tinted one (juice: sigma_s'
~ 0) is tinted glass, darker where it is deep; milk (alpha' > 0.99) far from its edges is
the white, opaque diffuse surface its measured coefficients predict (R_d ~ 0.9, 0.9,
0.75), and translucent only where the path is short; coffee (alpha' ~ 0.1, R_d ~ 0.01)
is dark, with the background showing through its thin edges. What it leaves out:
light scattered more than once that leaves the liquid elsewhere than it entered
(blurred, soft edges of milk against the background), and the liquid's own shadow of the
key light inside it.
"""

from __future__ import annotations

import numpy as np

#: the depth of liquid the key light crosses on its way to the shadow it casts, metres
SHADOW_PATH_M = 0.03


def extinction_per_m(absorption_per_m, scattering_per_m) -> np.ndarray:
    """sigma_t = sigma_a + sigma_s' per channel, (3,) 1/m."""
    return np.asarray(absorption_per_m, np.float64) + np.asarray(scattering_per_m, np.float64)


def transmittance(absorption_per_m, scattering_per_m, path_m) -> np.ndarray:
    """Beer-Lambert transmittance (..., 3) along paths of ``path_m`` (...) metres."""
    sigma_t = extinction_per_m(absorption_per_m, scattering_per_m)
    return np.exp(-np.asarray(path_m, np.float64)[..., None] * sigma_t)


def scattering_albedo(absorption_per_m, scattering_per_m) -> np.ndarray:
    """alpha' = sigma_s' / sigma_t per channel (3,), 0 where the liquid is clear."""
    sigma_t = extinction_per_m(absorption_per_m, scattering_per_m)
    return np.divide(np.asarray(scattering_per_m, np.float64), sigma_t, out=np.zeros(3), where=sigma_t > 0)


def diffuse_reflectance(absorption_per_m, scattering_per_m, ior: float) -> np.ndarray:
    """R_d per channel (3,): the share of the light entering a deep layer of the liquid
    that leaves it again, diffusely (Jensen et al. 2001, dipole approximation):

        R_d = alpha'/2 (1 + exp(-4/3 A sqrt(3 (1 - alpha')))) exp(-sqrt(3 (1 - alpha'))),

    A = (1 + F_dr) / (1 - F_dr), F_dr = -1.440 / n^2 + 0.710 / n + 0.668 + 0.0636 n
    (the diffuse Fresnel reflectance inside a boundary of relative index n)."""
    albedo = scattering_albedo(absorption_per_m, scattering_per_m)
    n = float(ior)
    f_dr = -1.440 / n**2 + 0.710 / n + 0.668 + 0.0636 * n
    a = (1.0 + f_dr) / (1.0 - f_dr)
    root = np.sqrt(3.0 * (1.0 - albedo))
    return albedo / 2.0 * (1.0 + np.exp(-4.0 / 3.0 * a * root)) * np.exp(-root)


def has_medium(absorption_per_m, scattering_per_m) -> bool:
    """Whether the liquid absorbs or scatters at all (else the shader skips the medium)."""
    return bool(np.any(extinction_per_m(absorption_per_m, scattering_per_m) > 0.0))


def shadow_transmittance(absorption_per_m, scattering_per_m) -> float:
    """The share of the key light the liquid's body lets through to its shadow, besides
    what refraction bends aside: the mean over channels through SHADOW_PATH_M."""
    return float(np.mean(transmittance(absorption_per_m, scattering_per_m, SHADOW_PATH_M)))


def shade(behind_radiance, irradiance, path_m, absorption_per_m, scattering_per_m, ior: float) -> np.ndarray:
    """Radiance (..., 3) leaving the liquid towards the eye under its surface: what is
    seen through it, ``behind_radiance`` (..., 3), attenuated along ``path_m`` (...), plus
    the diffuse term for the environment's ``irradiance`` (..., 3) at the surface."""
    t = transmittance(absorption_per_m, scattering_per_m, path_m)
    r_d = diffuse_reflectance(absorption_per_m, scattering_per_m, ior)
    return t * np.asarray(behind_radiance, np.float64) + (1.0 - t) * r_d * np.asarray(irradiance, np.float64) / np.pi
