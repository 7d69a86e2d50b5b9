"""Catalogue of spherically mounted retroreflectors (SMRs) the emulated tracker can measure.

An SMR is a cube-corner reflector set in a steel sphere so that its optical centre (the cube
corner's vertex, for an air-path reflector) sits at the sphere centre. What matters to the
measurement, per type:

- **diameter**: the sphere; the **surface offset** (the radius) is what a probing software adds
  along the surface normal when the sphere touches a part;
- **ADM offset**: how far the optical centre lies behind the sphere centre along the beam, i.e.
  what the distance meter reads beyond the sphere centre (zero by design for air-path
  reflectors, whose vertex is set at the centre);
- **centering tolerance**: the manufacturing limit on the optical centre's distance from the
  sphere centre ("centering of optics" on the data sheets);
- **acceptance angle**: the half-angle of the cone about the SMR axis within which the beam is
  returned.

``ideal`` is the emulator's error-free reflector (no centering error, no ADM offset, no
acceptance limit of its own, so ``visibility.acceptance_angle_rad`` alone decides): the default,
so that a rig without ``errors.reflector`` behaves as before the catalogue existed.

The figures are the vendors' data-sheet values for the precision (±0.0005 in) grade of air-path
reflectors; each entry cites its source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mypy_extensions import mypyc_attr

INCH_M = 0.0254


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class Reflector:
    """One SMR type (a catalogue entry; lengths in metres, angles in radians)."""

    name: str
    diameter_m: float
    adm_offset_m: float
    centering_tolerance_m: float
    acceptance_half_angle_rad: float
    description: str

    @property
    def surface_offset_m(self) -> float:
        """Distance from the sphere centre to a surface it touches: the radius."""
        return 0.5 * self.diameter_m


# Air-path reflectors: the vertex coincides with the sphere centre by construction (FARO patent
# WO 2016/153527 A1, claim 1: "the partially spherical outer surface having a sphere center
# coincident with the vertex"), so the ADM offset is zero and only the centering tolerance
# remains. Centering ±0.0005 in = ±12.7 µm: Hubbs Machine and PLX precision-grade SMR data
# sheets (also the figure in the brief of issue 12). Acceptance ±30°: Leica/FARO 1.5-inch SMR
# data sheets (the figure core/visibility.py cites).
_ACCEPTANCE_AIR_RAD = math.radians(30.0)
_CENTERING_PRECISION_M = 0.0005 * INCH_M

CATALOGUE: tuple[Reflector, ...] = (
    Reflector('ideal', 1.5 * INCH_M, 0.0, 0.0, math.pi,
              'error-free 1.5-inch SMR: no centering error, no acceptance limit of its own'),
    Reflector('rrr_1.5in', 1.5 * INCH_M, 0.0, _CENTERING_PRECISION_M, _ACCEPTANCE_AIR_RAD,
              '1.5-inch air-path retroreflector (RRR), precision grade'),
    Reflector('rrr_0.875in', 0.875 * INCH_M, 0.0, _CENTERING_PRECISION_M, _ACCEPTANCE_AIR_RAD,
              '7/8-inch air-path retroreflector, precision grade'),
    Reflector('rrr_0.5in', 0.5 * INCH_M, 0.0, _CENTERING_PRECISION_M, _ACCEPTANCE_AIR_RAD,
              '0.5-inch air-path retroreflector, precision grade'),
    # Break-resistant 1.5-inch SMRs (protected air-path optics for the shop floor) are sold in
    # the standard ±0.001 in centering grade (Hubbs Machine data sheet): ±25.4 µm.
    Reflector('brr_1.5in', 1.5 * INCH_M, 0.0, 0.001 * INCH_M, _ACCEPTANCE_AIR_RAD,
              '1.5-inch break-resistant air-path retroreflector, standard grade'),
)

REFLECTORS: dict[str, Reflector] = {r.name: r for r in CATALOGUE}
REFLECTOR_NAMES: tuple[str, ...] = tuple(REFLECTORS)


def reflector(name: str) -> Reflector:
    """The catalogue entry ``name``; ``ValueError`` naming the known types otherwise."""
    try:
        return REFLECTORS[name]
    except KeyError:
        raise ValueError(f'unknown reflector {name!r}; known: {", ".join(REFLECTOR_NAMES)}') \
            from None


def optical_offset_m(entry: Reflector, centering_deviation_m: float) -> float:
    """How far the optical centre lies behind the sphere centre along the beam [m]: the type's
    ADM offset plus this sphere's centering deviation (its component along the beam)."""
    return entry.adm_offset_m + centering_deviation_m
