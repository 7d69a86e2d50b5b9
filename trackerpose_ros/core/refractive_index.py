"""Refractive index of moist air: Ciddor (1996) and the modified Edlén equation.

Both follow the NIST Engineering Metrology Toolbox "Refractive Index of Air Calculator"
(J. A. Stone and J. H. Zimmerman, https://emtoolbox.nist.gov/Wavelength/Documentation.asp),
Appendix A:

- A-I   saturation vapour pressure (IAPWS 1997 over water for t ≥ 0 °C, IAPWS 1993 over ice below);
- A-II  water-vapour mole fraction with the enhancement factor of Giacomo (1982);
- A-III P. E. Ciddor, "Refractive index of air: new equations for the visible and near
        infrared", Appl. Opt. 35, 1566–1573 (1996);
- A-IV  Edlén (1966) as updated by K. P. Birch and M. J. Downs, Metrologia 30, 155–162 (1993)
        and 31, 315–316 (1994), with NIST's water-vapour term; CO₂ fixed at 450 µmol/mol.

Inputs: vacuum wavelength [m], temperature [°C], pressure [Pa], relative humidity as a fraction
0…1 (with respect to water at t ≥ 0 °C and to ice below, as NIST), CO₂ mole fraction [µmol/mol].
Every function broadcasts over numpy arrays and returns a float for scalar inputs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

# Red He-Ne laser, iodine-stabilised value rounded as used by trackers' interferometers.
HENE_VACUUM_WAVELENGTH_M = 632.991e-9

# NIST EMT §VI: limits of the calculator's inputs for the Ciddor equation.
VALID_TEMPERATURE_C = (-40.0, 100.0)
VALID_PRESSURE_PA = (10e3, 140e3)
VALID_RELATIVE_HUMIDITY = (0.0, 1.0)
VALID_WAVELENGTH_M = (300e-9, 1700e-9)
VALID_CO2_PPM = (0.0, 2000.0)

_KELVIN = 273.15

# NIST EMT A-I: IAPWS-IF97 saturation-pressure equation coefficients (over water).
_K = (1.16705214528e3, -7.24213167032e5, -1.70738469401e1, 1.20208247025e4,
      -3.23255503223e6, 1.49151086135e1, -4.82326573616e3, 4.05113405421e5,
      -2.38555575678e-1, 6.50175348448e2)
# NIST EMT A-I: sublimation pressure over ice (IAPWS 1993).
_ICE_A1, _ICE_A2 = -13.928169, 34.7078238
_TRIPLE_POINT_K, _TRIPLE_POINT_PA = 273.16, 611.657

# NIST EMT A-II: enhancement factor f = α + β p + γ t² (Giacomo 1982).
_ALPHA, _BETA, _GAMMA = 1.00062, 3.14e-8, 5.6e-7

# NIST EMT A-III: Ciddor's constants (wavenumbers in µm⁻¹).
_W = (295.235, 2.6422, -0.032380, 0.004028)
_K0, _K1, _K2, _K3 = 238.0185, 5792105.0, 57.362, 167917.0
_A0, _A1, _A2 = 1.58123e-6, -2.9331e-8, 1.1043e-10
_B0, _B1 = 5.707e-6, -2.051e-8
_C0, _C1 = 1.9898e-4, -2.376e-6
_D, _E = 1.83e-11, -0.765e-8
_P_R1, _T_R1 = 101325.0, 288.15
_Z_A = 0.9995922115
_RHO_VS = 0.00985938
_GAS_CONSTANT = 8.314472
_M_V = 0.018015

# NIST EMT A-IV: modified Edlén constants.
_ED_A, _ED_B, _ED_C, _ED_D = 8342.54, 2406147.0, 15998.0, 96095.43
_ED_E, _ED_F, _ED_G = 0.601, 0.00972, 0.003661


def _out(value: np.ndarray) -> np.ndarray | float:
    return value if np.ndim(value) else float(value)


def _wavenumber_squared_per_um2(wavelength_vac_m: np.ndarray) -> np.ndarray:
    return (1e-6 / np.asarray(wavelength_vac_m, dtype=float)) ** 2


def saturation_vapour_pressure_pa(temperature_c: np.ndarray) -> np.ndarray | float:
    """Saturation vapour pressure [Pa]: over water for t ≥ 0 °C, over ice below (NIST EMT A-I)."""
    t_k = np.asarray(temperature_c, dtype=float) + _KELVIN
    omega = t_k + _K[8] / (t_k - _K[9])
    a = omega ** 2 + _K[0] * omega + _K[1]
    b = _K[2] * omega ** 2 + _K[3] * omega + _K[4]
    c = _K[5] * omega ** 2 + _K[6] * omega + _K[7]
    water = 1e6 * (2.0 * c / (-b + np.sqrt(b ** 2 - 4.0 * a * c))) ** 4
    theta = t_k / _TRIPLE_POINT_K
    ice = _TRIPLE_POINT_PA * np.exp(_ICE_A1 * (1.0 - theta ** -1.5)
                                    + _ICE_A2 * (1.0 - theta ** -1.25))
    return _out(np.where(t_k >= _KELVIN, water, ice))


def _ciddor_terms(wavelength_vac_m, temperature_c, pressure_pa, relative_humidity, co2_ppm):
    """Density ratios and reduced refractivities of Ciddor's equation (NIST EMT A-III)."""
    t = np.asarray(temperature_c, dtype=float)
    p = np.asarray(pressure_pa, dtype=float)
    co2 = np.asarray(co2_ppm, dtype=float)
    t_k = t + _KELVIN
    enhancement = _ALPHA + _BETA * p + _GAMMA * t ** 2
    x_v = relative_humidity * enhancement * saturation_vapour_pressure_pa(t) / p
    s = _wavenumber_squared_per_um2(wavelength_vac_m)
    r_as = 1e-8 * (_K1 / (_K0 - s) + _K3 / (_K2 - s))
    r_vs = 1.022e-8 * (_W[0] + _W[1] * s + _W[2] * s ** 2 + _W[3] * s ** 3)
    m_a = 0.0289635 + 1.2011e-8 * (co2 - 400.0)
    r_axs = r_as * (1.0 + 5.34e-7 * (co2 - 450.0))
    z_m = (1.0 - (p / t_k) * (_A0 + _A1 * t + _A2 * t ** 2 + (_B0 + _B1 * t) * x_v
                              + (_C0 + _C1 * t) * x_v ** 2)
           + (p / t_k) ** 2 * (_D + _E * x_v ** 2))
    rho_axs = _P_R1 * m_a / (_Z_A * _GAS_CONSTANT * _T_R1)
    rho_v = x_v * p * _M_V / (z_m * _GAS_CONSTANT * t_k)
    rho_a = (1.0 - x_v) * p * m_a / (z_m * _GAS_CONSTANT * t_k)
    return s, rho_a / rho_axs, rho_v / _RHO_VS, r_axs, r_vs, co2


def ciddor_index(wavelength_vac_m: ArrayLike, temperature_c: ArrayLike,
                 pressure_pa: ArrayLike, relative_humidity: ArrayLike,
                 co2_ppm: ArrayLike = 450.0) -> np.ndarray | float:
    """Phase refractive index of moist air, Ciddor (1996) as in NIST EMT A-III.

    Parameters
    ----------
    wavelength_vac_m : array_like
        Vacuum wavelength [m].
    temperature_c : array_like
        Air temperature [°C].
    pressure_pa : array_like
        Air pressure [Pa].
    relative_humidity : array_like
        Relative humidity, fraction 0…1.
    co2_ppm : array_like
        CO₂ mole fraction [µmol/mol].

    Returns
    -------
    float or ndarray
        The index ``n`` (dimensionless).
    """
    _, ratio_a, ratio_v, r_axs, r_vs, _ = _ciddor_terms(
        wavelength_vac_m, temperature_c, pressure_pa, relative_humidity, co2_ppm)
    return _out(1.0 + ratio_a * r_axs + ratio_v * r_vs)


def ciddor_group_index(wavelength_vac_m: ArrayLike, temperature_c: ArrayLike,
                       pressure_pa: ArrayLike, relative_humidity: ArrayLike,
                       co2_ppm: ArrayLike = 450.0) -> np.ndarray | float:
    """Group refractive index ``n_g = n − λ dn/dλ`` of Ciddor's equation, for an ADM.

    The reduced refractivities are replaced by their group counterparts ``r + 2 S dr/dS``
    (``S = 1/λ²``), the densities being independent of wavelength; Ciddor and Hill, Appl. Opt.
    38, 1663–1667 (1999), show the Lorentz–Lorenz correction to this is negligible in air.
    Arguments as :func:`ciddor_index`.
    """
    s, ratio_a, ratio_v, r_axs, r_vs, co2 = _ciddor_terms(
        wavelength_vac_m, temperature_c, pressure_pa, relative_humidity, co2_ppm)
    dr_as_ds = 1e-8 * (_K1 / (_K0 - s) ** 2 + _K3 / (_K2 - s) ** 2)
    dr_axs_ds = dr_as_ds * (1.0 + 5.34e-7 * (co2 - 450.0))
    dr_vs_ds = 1.022e-8 * (_W[1] + 2.0 * _W[2] * s + 3.0 * _W[3] * s ** 2)
    return _out(1.0 + ratio_a * (r_axs + 2.0 * s * dr_axs_ds)
                + ratio_v * (r_vs + 2.0 * s * dr_vs_ds))


def edlen_index(wavelength_vac_m: np.ndarray, temperature_c: np.ndarray,
                pressure_pa: np.ndarray, relative_humidity: np.ndarray) -> np.ndarray | float:
    """Phase refractive index of moist air, modified Edlén equation (NIST EMT A-IV).

    Birch and Downs (1993, 1994) for dry air with 450 µmol/mol CO₂ (the equation has no CO₂
    input) and NIST's water-vapour term. Arguments as :func:`ciddor_index`.
    """
    t = np.asarray(temperature_c, dtype=float)
    p = np.asarray(pressure_pa, dtype=float)
    s = _wavenumber_squared_per_um2(wavelength_vac_m)
    p_v = relative_humidity * saturation_vapour_pressure_pa(t)
    n_s_minus_1 = 1e-8 * (_ED_A + _ED_B / (130.0 - s) + _ED_C / (38.9 - s))
    x = (1.0 + 1e-8 * (_ED_E - _ED_F * t) * p) / (1.0 + _ED_G * t)
    n_tp = 1.0 + p * n_s_minus_1 * x / _ED_D
    return _out(n_tp - 1e-10 * (292.75 / (t + _KELVIN)) * (3.7345 - 0.0401 * s) * p_v)


def within_validity(temperature_c: ArrayLike, pressure_pa: ArrayLike,
                    relative_humidity: ArrayLike,
                    wavelength_vac_m: ArrayLike = HENE_VACUUM_WAVELENGTH_M,
                    co2_ppm: ArrayLike = 450.0) -> np.ndarray | bool:
    """Whether the inputs lie inside the stated range of validity (NIST EMT §VI limits).

    Returns a bool (or a bool array for array inputs); callers decide whether to warn.
    """
    def inside(value, limits):
        return (np.asarray(value) >= limits[0]) & (np.asarray(value) <= limits[1])

    ok = (inside(temperature_c, VALID_TEMPERATURE_C) & inside(pressure_pa, VALID_PRESSURE_PA)
          & inside(relative_humidity, VALID_RELATIVE_HUMIDITY)
          & inside(wavelength_vac_m, VALID_WAVELENGTH_M) & inside(co2_ppm, VALID_CO2_PPM))
    return ok if np.ndim(ok) else bool(ok)


# CONTRACT.md "Refractive index": the nominal air (T [°C], p [Pa], RH, CO2 [µmol/mol]), and the
# phase index the raw distance assumes in it; an ADM's raw distance assumes its group index.
NOMINAL_AIR = (20.0, 101325.0, 0.5, 450.0)
NOMINAL_REFRACTIVE_INDEX = float(ciddor_index(HENE_VACUUM_WAVELENGTH_M, *NOMINAL_AIR))
NOMINAL_GROUP_INDEX = float(ciddor_group_index(HENE_VACUUM_WAVELENGTH_M, *NOMINAL_AIR))
