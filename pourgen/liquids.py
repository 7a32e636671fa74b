"""Named liquids with their physical and optical properties in SI units, one table.

The solver takes density, kinematic viscosity and surface tension (``sim.liquid``, through
:class:`pourgen.units.Units`); the renderer takes the index of refraction and the optical
absorption and scattering coefficients (render variable ``liquid``). Values are for room
temperature (20-25 degC). Optical coefficients are per RGB channel in 1/m, for
wavelengths near 650, 550 and 450 nm; ``scattering_per_m`` is the reduced scattering
coefficient sigma_s' = sigma_s (1 - g), with an isotropic phase function, as the
measurements below give it.

Sources (the ``source`` of each entry says which applies to which value):

- [JMLH01] Jensen, Marschner, Levoy, Hanrahan, "A Practical Model for Subsurface Light
  Transport", SIGGRAPH 2001, table of measured sigma_s' and sigma_a (mm^-1), as pbrt-v3
  ships it (src/core/medium.cpp).
- [NGDRNJ06] Narasimhan, Gupta, Donner, Ramamoorthi, Nayar, Jensen, "Acquiring Scattering
  Properties of Participating Media by Dilution", SIGGRAPH 2006 (mm^-1, same table).
- [PF97] Pope and Fry, "Absorption spectrum (380-700 nm) of pure water", Applied Optics
  36 (1997): 0.0092 (450 nm), 0.0565 (550 nm), 0.340 (650 nm) 1/m.
- [CRC] CRC Handbook of Chemistry and Physics: water's density, viscosity, surface tension.
- [ICUMSA] refractive index of sucrose solutions by degrees Brix (sugar refractometry).
- Oil and honey values are typical handbook figures (Kinematic viscosity of olive oil
  84 mPa s / 911 kg/m^3 at 20 degC; honey 2-20 Pa s with its water content, Yanniotis et
  al., J. Food Eng. 2006); their colours are estimates (see each entry), marked so.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass

from pourgen.errors import UserError

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Liquid:
    """One liquid.

    Attributes:
        name: its key in configs (``sim.liquid``, ``render.liquid``).
        density_kg_m3: mass density.
        viscosity_m2_s: kinematic viscosity (dynamic viscosity / density).
        surface_tension_n_m: against air.
        ior: index of refraction (visible, ~589 nm).
        absorption_per_m: sigma_a per RGB channel, 1/m.
        scattering_per_m: reduced scattering sigma_s' per RGB channel, 1/m.
        source: where each value comes from.
    """

    name: str
    density_kg_m3: float
    viscosity_m2_s: float
    surface_tension_n_m: float
    ior: float
    absorption_per_m: RGB
    scattering_per_m: RGB
    source: str

    def as_meta(self) -> dict:
        """Plain values for a record's meta.json."""
        return {"liquid": self.name, "density_kg_m3": self.density_kg_m3, "viscosity_m2_s": self.viscosity_m2_s,
                "surface_tension_n_m": self.surface_tension_n_m, "ior": self.ior,
                "absorption_per_m": list(self.absorption_per_m), "scattering_per_m": list(self.scattering_per_m)}


def _per_mm(values: tuple[float, float, float], scale: float = 1.0) -> RGB:
    """mm^-1 (as the measurement tables give them) -> 1/m, times ``scale`` (a dilution)."""
    return tuple(round(1000.0 * v * scale, 6) for v in values)


#: brewed filter coffee is about 1.3 % dissolved solids, espresso about 9 %: Beer-Lambert
#: coefficients scale with concentration, so brewed coffee is espresso diluted 1:7
BREWED_COFFEE_DILUTION = 1.0 / 7.0

LIQUIDS: dict[str, Liquid] = {liquid.name: liquid for liquid in (
    Liquid("water", 998.0, 1.0e-6, 0.072, 1.333, (0.340, 0.0565, 0.0092), (0.0, 0.0, 0.0),
           "density, viscosity (1.002 mPa s at 20 degC), surface tension (72.8 mN/m at 20 degC, 72.0 at 25): "
           "[CRC], rounded as the solver always took them; IOR 1.333 [CRC]; absorption [PF97]; scattering of "
           "pure water (~0.002 1/m) neglected"),
    Liquid("apple_juice", 1045.0, 1.45e-6, 0.062, 1.350, _per_mm((0.012957, 0.023741, 0.052184)),
           _per_mm((0.00013612, 0.00015836, 0.000227)),
           "clarified juice at 11.5 degBrix: density 1045 kg/m^3 and IOR 1.350 from the Brix tables [ICUMSA]; "
           "dynamic viscosity ~1.5 mPa s at 20 degC (clarified apple juice, Constenla et al., J. Food Sci. 1989); "
           "surface tension ~62 mN/m (fruit juices 60-70); absorption and scattering measured [NGDRNJ06]"),
    Liquid("coffee", 1001.0, 0.95e-6, 0.055, 1.335, _per_mm((4.7984, 6.5751, 8.8493), BREWED_COFFEE_DILUTION),
           _per_mm((0.72378, 0.84557, 1.0247), BREWED_COFFEE_DILUTION),
           "brewed black coffee (1.3 % dissolved solids) at room temperature: density and viscosity about "
           "water's (0.95 mPa s); surface tension ~55 mN/m (coffee's surfactants lower water's; estimate); "
           "IOR 1.335 (1.5 degBrix [ICUMSA]); absorption and scattering: espresso [NGDRNJ06] diluted 1:7 "
           "(BREWED_COFFEE_DILUTION)"),
    Liquid("milk", 1030.0, 1.94e-6, 0.046, 1.346, _per_mm((0.0011, 0.0024, 0.014)), _per_mm((2.55, 3.21, 3.77)),
           "whole milk at 20 degC: density 1030 kg/m^3, dynamic viscosity 2.0 mPa s, surface tension ~46 mN/m, "
           "IOR 1.346 of its serum (Walstra et al., Dairy Science and Technology); absorption and scattering "
           "measured [JMLH01] 'Wholemilk'"),
    Liquid("olive_oil", 911.0, 9.2e-5, 0.032, 1.467, (15.0, 9.0, 150.0), (0.5, 0.5, 0.5),
           "olive oil at 20 degC: density 911 kg/m^3, dynamic viscosity 84 mPa s, surface tension 32 mN/m, "
           "IOR 1.467 (handbook values); absorption an estimate from the absorbance spectra of virgin olive "
           "oil (chlorophyll near 670 nm, carotenoids at 400-480 nm: absorbances of about 0.065, 0.04 and 0.65 "
           "per cm over the red, green and blue bands); "
           "scattering an estimate for a filtered oil"),
    Liquid("honey", 1420.0, 7.0e-3, 0.052, 1.490, (5.0, 18.0, 60.0), (1.0, 1.0, 1.0),
           "liquid honey at 20 degC with 18 % water: density 1420 kg/m^3, IOR 1.490 (honey refractometry "
           "tables), dynamic viscosity 10 Pa s (2-20 Pa s with water content, Yanniotis et al. 2006), surface "
           "tension ~52 mN/m; absorption an estimate for a light amber honey (through 8 cm it passes about "
           "70 %, 25 % and 1 % of red, green and blue); scattering an estimate (pollen, fine crystals)"),
)}

#: the liquid the paper poured, and the default of ``sim.liquid``
DEFAULT_LIQUID = "water"


def get_liquid(name: str, key: str = "liquid") -> Liquid:
    """The liquid ``name`` of :data:`LIQUIDS`; a UserError naming ``key`` and the choices."""
    try:
        return LIQUIDS[name]
    except (KeyError, TypeError):
        raise UserError(f"{key} = {name!r}: not a known liquid; one of {', '.join(LIQUIDS)}") from None


def match_liquids(pattern: str, key: str = "liquid") -> list[str]:
    """The names of :data:`LIQUIDS` matching the glob ``pattern`` ("*", "*milk*"), in
    table order; a UserError if none does."""
    names = [name for name in LIQUIDS if fnmatch.fnmatchcase(name, pattern)]
    if not names:
        raise UserError(f"{key} = {pattern!r}: matches no liquid; they are {', '.join(LIQUIDS)}")
    return names
