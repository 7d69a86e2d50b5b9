"""PSD optics, photocurrents, analogue front end and ADC: one raw ADC block per trigger.

Chain (DESIGN.md §2, "Geometry" and "PSD and ADC"):

1. lateral offset ``d`` of the SMR centre from the beam axis (``spherical.lateral_offset_m``) →
   spot on the PSD at ``2 d`` times the receiver optics gain, shifted by the bench misalignment
   and distorted by the pin-cushion nonlinearity (:func:`spot_position_m`);
2. four electrode photocurrents (:func:`electrode_currents_a`): the signal current divided
   bilinearly between the corner electrodes, plus an equal share of ambient light and dark current;
3. transimpedance front end with per-channel gain mismatch and offset (:func:`front_end`);
4. AD9238 12-bit codes, ``samples_per_trigger`` samples per channel (:func:`adc_codes`).

Electrodes sit at the corners of the active square, in the order of the ADC rows X1, X2, Y1, Y2:
X1 at (−x, −y), X2 at (+x, +y), Y1 at (+x, −y), Y2 at (−x, +y). With ``u = 2 x / L`` and
``w = 2 y / L`` the bilinear split

    X1 = I (1 − u)(1 − w) / 4,   X2 = I (1 + u)(1 + w) / 4,
    Y1 = I (1 + u)(1 − w) / 4,   Y2 = I (1 − u)(1 + w) / 4

is inverted exactly by the centroid formula of CONTRACT.md (``trackerpose_ros.core.centroid``).
PSD ``x`` runs along the beam basis vector ``h`` (increasing azimuth), ``y`` along ``v``
(increasing elevation).

Noise: shot noise of every photocurrent and the front end's input-referred current noise over
``noise_bandwidth_hz`` (the samples of a block are taken further apart than the front end's
correlation time, so their noise is independent); a per-block fluctuation of each electrode's
ambient share (lamp flicker, moving shadows: slow against a block, independent between
electrodes); and the ADC's own noise from its SNR. Quantisation rounds to the nearest code and
clips to 0…4095.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import check_shape, param, validate
from trackerpose_ros.core.randomness import NormalStream

ADC_BITS = 12
ADC_LEVELS = 2 ** ADC_BITS
ADC_MAX_CODE = ADC_LEVELS - 1
ELEMENTARY_CHARGE_C = 1.602176634e-19  # SI 2019, exact
# The nonlinearity is specified over the central zone of 80 % of the active length (the usual
# data-sheet zone of pin-cushion PSDs): radius 0.4 L.
NONLINEARITY_ZONE_FRACTION = 0.4


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class PsdParams:
    """PSD, receiver optics, front end and ADC (the ``psd.`` parameters of ``psd_adc_emulator``)."""

    # Paper §3 / Table 1: SiTek pin-cushion PSD with an active area of 20 mm × 20 mm.
    effective_length_m: float = param(0.020, 'active length L of the square PSD', 'm',
                                      low=1e-3, high=0.1)
    # A retroreflector returns the beam displaced by twice the lateral offset (DESIGN.md §2);
    # relay optics in front of the PSD may scale it.
    receiver_gain: float = param(1.0, 'spot displacement per twice the lateral offset', '',
                                 low=0.01, high=100.0)
    # He–Ne source of milliwatt level (paper §3); after the SMR and the beam splitter that feeds
    # the PSD about a tenth of it reaches the detector (assumed).
    return_power_w: float = param(100e-6, 'returned laser power at the PSD', 'W',
                                  low=0.0, high=0.01)
    # Hamamatsu S1880 data sheet: 0.6 A/W at the 920 nm peak; about 0.42 A/W at 633 nm read
    # from its spectral response curve.
    responsivity_a_per_w: float = param(0.42, 'PSD responsivity at 633 nm', 'A/W',
                                        low=0.01, high=1.0)
    # Hamamatsu S1880 data sheet: dark current 1.0 nA typ. (VR = 5 V).
    dark_current_a: float = param(1.0e-9, 'PSD dark current (all electrodes)', 'A',
                                  low=0.0, high=1e-6)
    # Hamamatsu S1880 data sheet: saturation current 0.5 mA (VR = 5 V, RL = 1 kΩ).
    saturation_current_a: float = param(0.5e-3, 'PSD saturation photocurrent (total)', 'A',
                                        low=1e-6, high=0.1)
    # Paper §3: the PSD's specified nonlinearity is about ±0.8 %. Modelled as a radial
    # pin-cushion distortion, relative position error at the edge of the zone of 80 % of L.
    nonlinearity: float = param(0.008, 'relative position error at radius 0.4 L (pin-cushion)',
                                '', low=-0.1, high=0.1)
    # Si photodiode short-circuit current per lux and area: ≈1e-3 A/(lx·m²) for white LED or
    # fluorescent light (≈300 lm/W, ≈0.3 A/W), ≈5e-3 for a 2856 K lamp (Hamamatsu Si photodiode
    # data sheets, Isc at 100 lx); mixed lab lighting assumed.
    ambient_responsivity_a_per_lx_m2: float = param(
        2.0e-3, 'ambient photocurrent per illuminance and detector area', 'A/(lx*m^2)',
        low=0.0, high=0.1)
    # Fraction of the illuminance at the sensor head that reaches the active area through the
    # receiver housing and aperture: a diffuse field within a ±1.8° acceptance cone passes
    # sin²(1.8°) ≈ 1e-3 (assumed). 1000 lx then give ≈0.8 µA, ≈2 % of the return.
    ambient_coupling: float = param(1.0e-3, 'fraction of the ambient illuminance reaching the '
                                    'detector', '', low=0.0, high=1.0)
    # Mains flicker and moving shadows; 11.5 % chosen so that at 1000 lx, with the coupling
    # above, the repeatability is 7.5× worse without the filter, the paper's ratio (§5.3, Table 4:
    # σ 0.0239 without, 0.0032 with).
    ambient_fluctuation: float = param(0.115, 'relative fluctuation of each electrode ambient '
                                       'share per block', '', low=0.0, high=1.0)
    interference_filter: bool = param(True, 'interference filter for the 633 nm band in front '
                                      'of the PSD')
    # A 10 nm band-pass at 633 nm: hard-coated filters reach ≈90 % peak transmission, and the
    # band holds ≈2 % of the Si-weighted broadband ambient light (≈500 nm wide, assumed).
    filter_ambient_transmission: float = param(0.02, 'filter transmission of ambient light', '',
                                               low=0.0, high=1.0)
    filter_laser_transmission: float = param(0.9, 'filter transmission at 633 nm', '',
                                             low=0.01, high=1.0)
    # Chosen so that the whole return (one electrode at a corner) stays below the ADC span:
    # 100 µW · 0.42 A/W · 39 kΩ = 1.64 V < 2 V.
    transimpedance_v_per_a: float = param(39e3, 'I/V conversion gain per channel', 'V/A',
                                          low=1.0, high=1e9)
    # 0.1 % feedback resistors plus ADC gain error (assumed); order X1, X2, Y1, Y2.
    channel_gain_mismatch: tuple = param((0.003, -0.002, 0.004, -0.001),
                                         'relative gain error per channel X1, X2, Y1, Y2', '',
                                         low=-0.5, high=0.5, length=4)
    # Op-amp offsets on a small positive pedestal that keeps the dark level above code 0
    # (assumed); order X1, X2, Y1, Y2.
    channel_offsets_v: tuple = param((0.0030, 0.0045, 0.0020, 0.0035),
                                     'output offset per channel X1, X2, Y1, Y2', 'V',
                                     low=-1.0, high=1.0, length=4)
    # Op-amp voltage noise across the PSD capacitance (S1880: 300 pF) dominates the 39 kΩ
    # resistor's 0.65 pA/√Hz near the band edge (assumed 10 pA/√Hz over 1 MHz). The block
    # position noise is then ≈1.4 µm, near the S1880 data sheet's position resolution of 1.5 µm.
    input_noise_a_per_rthz: float = param(10e-12, 'input-referred current noise density',
                                          'A/sqrt(Hz)', low=0.0, high=1e-6)
    noise_bandwidth_hz: float = param(1.0e6, 'front-end noise bandwidth (0: no analogue noise)',
                                      'Hz', low=0.0, high=32.5e6)
    # AD9238 data sheet: 12 bit, 65 MSPS, input span 1 V or 2 V p-p (internal reference).
    adc_span_v: float = param(2.0, 'ADC input span (code 0 to 4096)', 'V', low=0.1, high=10.0)
    # Ideal 12-bit SNR 6.02·12 + 1.76 = 74.0 dB (quantisation only); the AD9238 data sheet
    # gives ≈70 dB typical. Noise beyond quantisation is added to reach this SNR.
    adc_snr_db: float = param(74.0, 'ADC SNR for a full-scale sine (quantisation included)',
                              'dB', low=20.0, high=74.01)
    samples_per_trigger: int = param(16, 'ADC samples per channel per trigger (block width)',
                                     low=1, high=4096, read_only=True)
    # Bench experiment (paper §5.2, Table 3): laser head–PSD distance change and the beam tilt
    # in the y–z plane that turns it into a y shift z·tan(tilt); x stays insensitive.
    z_offset_m: float = param(0.0, 'laser head–PSD distance change (bench)', 'm',
                              low=-1.0, high=1.0)
    # Mechanical alignment of a bench PSD mount to ≈0.3° (assumed).
    tilt_rad: float = param(0.005, 'beam tilt towards y over the distance change', 'rad',
                            low=-0.5, high=0.5)

    def __post_init__(self) -> None:
        validate(self)


def adc_lsb_v(params: PsdParams) -> float:
    """Voltage of one ADC code [V]."""
    return params.adc_span_v / ADC_LEVELS


def spot_position_m(offset_m: np.ndarray, params: PsdParams) -> np.ndarray:
    """Effective spot position ``(x, y)`` [m] on the PSD for a lateral offset of the SMR.

    ``2 · offset · receiver_gain``, shifted in ``y`` by ``z_offset_m · tan(tilt_rad)``, then
    distorted radially: ``s (1 + nonlinearity · |s|² / r²)`` with ``r = 0.4 L``.
    """
    d = check_shape('offset_m', offset_m, (2,)).tolist()
    return np.array(spot_xy(d[0], d[1], params))


def spot_xy(offset_h_m: float, offset_v_m: float, params: PsdParams) -> tuple[float, float]:
    """:func:`spot_position_m` on Python floats (the per-trigger path)."""
    sx = 2.0 * params.receiver_gain * offset_h_m
    sy = 2.0 * params.receiver_gain * offset_v_m + params.z_offset_m * math.tan(params.tilt_rad)
    zone_m = NONLINEARITY_ZONE_FRACTION * params.effective_length_m
    scale = 1.0 + params.nonlinearity * (sx * sx + sy * sy) / (zone_m * zone_m)
    return sx * scale, sy * scale


def on_detector(spot_xy_m: Sequence[float], params: PsdParams) -> bool:
    """True while the spot lies on the active square (``|x|, |y| ≤ L/2``)."""
    half = 0.5 * params.effective_length_m
    return abs(spot_xy_m[0]) <= half and abs(spot_xy_m[1]) <= half


def signal_current_a(params: PsdParams) -> float:
    """Photocurrent of the returned beam [A], after the interference filter if fitted."""
    transmission = params.filter_laser_transmission if params.interference_filter else 1.0
    return params.return_power_w * params.responsivity_a_per_w * transmission


def ambient_current_a(illuminance_lx: float, params: PsdParams) -> float:
    """Mean ambient photocurrent over the whole detector [A], after the filter if fitted.

    ``illuminance · ambient_responsivity · L² · ambient_coupling · transmission``.
    """
    if not 0.0 <= illuminance_lx < math.inf:
        raise ValueError(f'illuminance_lx [lx] must be finite and >= 0, got {illuminance_lx!r}')
    transmission = params.filter_ambient_transmission if params.interference_filter else 1.0
    area_m2 = params.effective_length_m ** 2
    return (illuminance_lx * params.ambient_responsivity_a_per_lx_m2 * area_m2
            * params.ambient_coupling * transmission)


def electrode_currents_a(spot_xy_m: np.ndarray, signal_current_a: float,
                         ambient_current_a: float, params: PsdParams) -> np.ndarray:
    """Mean photocurrents [A] of the electrodes X1, X2, Y1, Y2.

    The signal is divided bilinearly (module docstring) and vanishes when the spot is off the
    detector; ambient light and dark current add an equal quarter each. A total above the
    saturation current scales all four down to it.
    """
    x, y = check_shape('spot_xy_m', spot_xy_m, (2,)).tolist()
    return np.array(electrode_currents(x, y, signal_current_a, ambient_current_a, params))


def electrode_currents(x_m: float, y_m: float, signal_current_a: float,
                       ambient_current_a: float, params: PsdParams) -> list[float]:
    """:func:`electrode_currents_a` on Python floats (the per-trigger path)."""
    base = 0.25 * (ambient_current_a + params.dark_current_a)
    currents = [base] * 4
    if signal_current_a > 0.0 and on_detector((x_m, y_m), params):
        u = 2.0 * x_m / params.effective_length_m
        w = 2.0 * y_m / params.effective_length_m
        quarter = 0.25 * signal_current_a
        currents = [base + quarter * (1.0 - u) * (1.0 - w), base + quarter * (1.0 + u) * (1.0 + w),
                    base + quarter * (1.0 + u) * (1.0 - w), base + quarter * (1.0 - u) * (1.0 + w)]
    total = sum(currents)
    if total > params.saturation_current_a:
        scale = params.saturation_current_a / total
        return [c * scale for c in currents]
    return currents


def channel_gains_v_per_a(params: PsdParams) -> tuple[float, ...]:
    """Transimpedance of each channel including its mismatch [V/A]."""
    return tuple(params.transimpedance_v_per_a * (1.0 + m) for m in params.channel_gain_mismatch)


def front_end(currents_a: np.ndarray, params: PsdParams) -> tuple[np.ndarray, np.ndarray]:
    """ADC input voltages and their white noise per sample.

    Returns
    -------
    voltages_v : ndarray (4,)
        ``transimpedance · (1 + mismatch) · I + offset`` per channel [V].
    noise_v_rms : ndarray (4,)
        Standard deviation per sample [V]: shot noise ``2 q I`` and input-referred noise
        density², over ``noise_bandwidth_hz``, through the channel gain.
    """
    currents = check_shape('currents_a', currents_a, (4,)).tolist()
    channels = [front_end_channel(i, g, o, params) for i, g, o in
                zip(currents, channel_gains_v_per_a(params), params.channel_offsets_v,
                    strict=True)]
    return np.array([c[0] for c in channels]), np.array([c[1] for c in channels])


def front_end_channel(current_a: float, gain_v_per_a: float, offset_v: float,
                      params: PsdParams) -> tuple[float, float]:
    """``(voltage_v, noise_v_rms)`` of one channel of :func:`front_end`."""
    density2 = 2.0 * ELEMENTARY_CHARGE_C * max(current_a, 0.0) \
        + params.input_noise_a_per_rthz ** 2
    return (gain_v_per_a * current_a + offset_v,
            gain_v_per_a * math.sqrt(density2 * params.noise_bandwidth_hz))


def adc_noise_v_rms(params: PsdParams) -> float:
    """ADC noise beyond quantisation [V rms] that brings the SNR down to ``adc_snr_db``."""
    full_scale_rms_v = params.adc_span_v / (2.0 * math.sqrt(2.0))
    total_v = full_scale_rms_v * 10.0 ** (-params.adc_snr_db / 20.0)
    quantisation_v2 = adc_lsb_v(params) ** 2 / 12.0
    return math.sqrt(max(total_v * total_v - quantisation_v2, 0.0))


def adc_codes(voltages_v: np.ndarray, params: PsdParams, rng: np.random.Generator, n: int,
              noise_v_rms: np.ndarray | float = 0.0) -> np.ndarray:
    """Sample each channel ``n`` times: add noise, quantise, clip; uint16 array (4, n).

    Parameters
    ----------
    voltages_v : ndarray (4,)
        Noise-free ADC input per channel over the block [V].
    params : PsdParams
        ADC span and SNR.
    rng : numpy.random.Generator
        Source of the analogue and ADC noise.
    n : int
        Samples per channel.
    noise_v_rms : float or ndarray (4,)
        White analogue noise per sample at the ADC input [V rms] (from :func:`front_end`).
    """
    volts = check_shape('voltages_v', voltages_v, (4,))
    inv_lsb = 1.0 / adc_lsb_v(params)
    sigma = np.sqrt(np.square(noise_v_rms) + adc_noise_v_rms(params) ** 2) * inv_lsb
    rows = quantise_rows((volts * inv_lsb).tolist(), np.broadcast_to(sigma, (4,)).tolist(),
                         rng.standard_normal(4 * n).tolist(), n)
    return np.array(rows, dtype=np.uint16)


def quantise_rows(mean_codes: list[float], sigma_codes: list[float],
                  standard_normal: list[float], n: int) -> list[list[int]]:
    """Codes ``rint(mean + σ · z)`` clipped to 0…4095: four rows (X1, X2, Y1, Y2) of ``n`` ints,
    from ``4 n`` standard normals ``z`` in row order and the per-channel mean and σ in codes.

    On Python floats (the per-trigger path; numpy's per-call cost dominated at 64 samples), the
    same codes as ``clip(rint(z · σ + mean), 0, 4095)``: ``z · σ + mean`` is numpy's IEEE
    operation, and for 0.5 < v < 4095 ``int(v + 0.5)`` is ⌊v + ½⌋ exactly (v + ½ is exact, or
    rounds only at a power of two, which is itself an integer), with a tie (v = k + ½, where
    ``code − v`` is exact) taken to the even code as ``rint`` does; v ≤ ½ gives 0.
    """
    top = float(ADC_MAX_CODE)
    rows: list[list[int]] = []
    for channel in range(4):
        mean = mean_codes[channel]
        sigma = sigma_codes[channel]
        row: list[int] = []
        for i in range(channel * n, channel * n + n):
            v = standard_normal[i] * sigma + mean
            if v <= 0.5:
                row.append(0)
            elif v >= top:
                row.append(ADC_MAX_CODE)
            else:
                code = int(v + 0.5)
                if code - v == 0.5 and code & 1:
                    code -= 1
                row.append(code)
        rows.append(row)
    return rows


def channel_calibration(params: PsdParams) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``channel_offsets`` [codes] and ``channel_gains`` that null this front end in the centroid.

    The offsets are the dark level (offset voltage plus the dark current's share) in codes; the
    gains undo the mismatch, so the corrected channels are ``transimpedance · I_signal / LSB``.
    """
    lsb = adc_lsb_v(params)
    mismatch = np.asarray(params.channel_gain_mismatch)
    dark_v = params.transimpedance_v_per_a * (1.0 + mismatch) * 0.25 * params.dark_current_a
    offsets = (np.asarray(params.channel_offsets_v) + dark_v) / lsb
    gains = 1.0 / (1.0 + mismatch)
    return tuple(float(v) for v in offsets), tuple(float(v) for v in gains)


class PsdAdc:
    """The PSD and its ADC: one raw block of codes per trigger.

    The per-trigger chain runs the functions above on Python floats for the four channels and
    quantises the block with :func:`quantise_rows` (as :func:`adc_codes` does); the noise comes
    through a :class:`~trackerpose_ros.core.randomness.NormalStream` of ``rng`` (the same values,
    in the same order, as the flicker draw (4) and the block draw (4, n) taken from ``rng``
    directly).

    Parameters
    ----------
    params : PsdParams
        Optics, detector, front end and ADC.
    rng : numpy.random.Generator
        The block's own noise source (e.g. ``randomness.block_rng(seed, 'psd')``).
    """

    def __init__(self, params: PsdParams, rng: np.random.Generator) -> None:
        self.params = params
        n = params.samples_per_trigger
        self._noise = NormalStream(rng, chunk=256 * (4 + 4 * n))
        self._gains = channel_gains_v_per_a(params)
        self._inv_lsb = 1.0 / adc_lsb_v(params)
        self._adc_noise_v2 = adc_noise_v_rms(params) ** 2
        self._signal_a = signal_current_a(params)

    def block(self, offset_m: np.ndarray, illuminance_lx: float,
              beam_present: bool = True) -> np.ndarray:
        """ADC codes (4, samples_per_trigger), uint16, rows X1, X2, Y1, Y2 (:meth:`block_rows`
        as an array: what ``/psd/raw`` carries)."""
        offset_h_m, offset_v_m = check_shape('offset_m', offset_m, (2,)).tolist()
        return np.array(self.block_rows(offset_h_m, offset_v_m, illuminance_lx, beam_present),
                        dtype=np.uint16)

    def block_rows(self, offset_h_m: float, offset_v_m: float, illuminance_lx: float,
                   beam_present: bool = True) -> list[list[int]]:
        """ADC codes as four rows X1, X2, Y1, Y2 of ``samples_per_trigger`` ints.

        Parameters
        ----------
        offset_h_m, offset_v_m : float
            Lateral offset ``(d_h, d_v)`` of the SMR centre from the beam axis [m].
        illuminance_lx : float
            Ambient illuminance at the PSD head (``/env/illuminance``) [lx]; the share
            ``ambient_coupling`` of it reaches the detector.
        beam_present : bool
            False while the beam is occluded: the PSD sees ambient light only.
        """
        p = self.params
        n = p.samples_per_trigger
        x_m, y_m = spot_xy(offset_h_m, offset_v_m, p)
        ambient = ambient_current_a(illuminance_lx, p)
        currents = electrode_currents(x_m, y_m, self._signal_a if beam_present else 0.0,
                                      ambient, p)
        flicker_a = 0.25 * ambient * p.ambient_fluctuation
        flicker = self._noise.take(4).tolist()
        means, sigmas = [], []
        for channel in range(4):
            voltage, noise = front_end_channel(
                max(currents[channel] + flicker_a * flicker[channel], 0.0),
                self._gains[channel], p.channel_offsets_v[channel], p)
            means.append(voltage * self._inv_lsb)
            sigmas.append(math.sqrt(noise * noise + self._adc_noise_v2) * self._inv_lsb)
        return quantise_rows(means, sigmas, self._noise.take(4 * n).tolist(), n)
