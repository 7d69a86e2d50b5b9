"""Distance modes of a laser tracker and what a beam break does to each.

A tracker measures range with an interferometer (IFM), an absolute distance meter (ADM), or the
IFM set by the ADM (the three modes FARO trackers offer; "IFM Set by ADM" is FARO's default,
SpatialAnalyzer user manual, FARO tracker settings):

- ``ifm``: the IFM counts fringes from a known start; a beam break loses the count, and the
  distance stays invalid until the SMR is homed again;
- ``adm``: every reading is absolute (noisier than the IFM); after a break the ADM acquires for
  ``adm_acquisition_time_s`` and then reads again;
- ``ifm_set_by_adm``: IFM readings; after a break the ADM acquires and sets the IFM to its
  reading, so the IFM carries that ADM reading's error until the next break or homing.

The IFM reading comes from the head (``TrackerHead.raw_distance_m``: ``L·n/n0`` plus σ 1.2 µm,
quantised); the meter adds the offset fixed when the IFM was last set. The ADM times the
modulation envelope, so it reads the group optical distance ``L·n_g/n0_g`` (``n_g`` the group
index, ``n0_g`` the nominal one; an ``adm`` tracker's raw distance is compensated with the group
index), with white noise of σ = (a + b·L) / 2: the accuracy ±(a + b·L) of
DESIGN.md's table (Leica AT500 manual, ISO 10360-10) is a maximum permissible error, and Leica's
data sheets give typical values as half the MPE. To set the IFM the tracker converts the ADM's
reading to the IFM's scale ``L·n/n0`` with its air data (emulated as exact: the setting error is
the ADM's noise).

**Homing** (the documented procedure, :meth:`DistanceMeter.request_homing`): the operator takes
the SMR to the tracker's home nest, whose distance is known, the tracker sets its IFM there, and
the operator brings the SMR back while the tracker follows it. It takes ``homing_time_s``; the
emulated SMR does not actually move, the meter is ``HOMING`` meanwhile (beam breaks do not
matter: the operator holds the SMR) and afterwards ``VALID`` with no offset if the beam is then on
the SMR, else ``LOST``. An ADM needs no homing.

The tracker starts homed (``VALID``, no offset), as ``TrackerDevice`` starts pointed at the SMR.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple, Protocol

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate

DISTANCE_MODES = ('ifm', 'adm', 'ifm_set_by_adm')


class DistancePhase(IntEnum):
    """What the distance meter is doing."""

    VALID = 0       # reading
    LOST = 1        # no reading: beam broken, or (IFM only) waiting to be homed
    ACQUIRING = 2   # the ADM acquires after the beam returned
    HOMING = 3      # the homing procedure runs


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class DistanceModeParams:
    """How the tracker measures distance (YAML prefix ``distance.`` of ``tracker_head``)."""

    mode: str = param('ifm_set_by_adm', 'ifm: interferometer, homing after a beam break; adm: '
                      'absolute distance meter; ifm_set_by_adm: the ADM sets the IFM after a '
                      'break', choices=DISTANCE_MODES)
    # Leica AT500 manual / ISO 10360-10 (DESIGN.md): ADM accuracy ±(10 µm + 0.3 µm/m).
    adm_accuracy_constant_m: float = param(10e-6, 'ADM accuracy (MPE), constant part a', 'm',
                                           low=0.0, high=1e-2)
    adm_accuracy_per_m: float = param(0.3e-6, 'ADM accuracy (MPE), part b proportional to the '
                                      'distance', 'm/m', low=0.0, high=1e-3)
    # Assumed: current trackers re-capture the distance on the fly within tens of milliseconds
    # of re-locking (older ADMs wanted the SMR held still for some tenths of a second).
    adm_acquisition_time_s: float = param(0.02, 'time the ADM needs to read after the beam '
                                          'returns', 's', low=0.0, high=60.0)
    # Assumed: walking the SMR to the home nest on the tracker and back takes ~10 s.
    homing_time_s: float = param(10.0, 'duration of the homing procedure', 's',
                                 low=0.0, high=3600.0)

    def __post_init__(self) -> None:
        validate(self)


class MeterState(NamedTuple):
    """The meter's phase and when the running procedure ends (scenario time [s], NaN if none)."""

    phase: DistancePhase
    until_s: float


class AdmAccuracy(Protocol):
    """What carries an ADM's accuracy ``a + b·L``: :class:`DistanceModeParams`, or the
    uncertainty models that name the fields as it does (``core.point_uncertainty``)."""

    @property
    def adm_accuracy_constant_m(self) -> float:
        """``a`` [m]."""

    @property
    def adm_accuracy_per_m(self) -> float:
        """``b`` [m/m]."""


def adm_sigma_m(params: AdmAccuracy, distance_m: float | np.ndarray) -> float | np.ndarray:
    """ADM noise σ [m] at ``distance_m`` (float or array): half the accuracy ``a + b·L``."""
    return 0.5 * (params.adm_accuracy_constant_m + params.adm_accuracy_per_m * distance_m)


def next_state(state: MeterState, params: DistanceModeParams, tau_s: float,
               beam_on_target: bool) -> MeterState:
    """The meter's state after a sample at ``tau_s`` with the beam on the SMR or not.

    Homing ends at its time whatever the beam did meanwhile; otherwise a broken beam loses the
    distance; when the beam is back an ADM (modes ``adm``, ``ifm_set_by_adm``) starts acquiring,
    and an acquisition that has run its time makes the distance valid.
    """
    phase, until_s = state
    if phase == DistancePhase.HOMING:
        if tau_s < until_s:
            return state
        return MeterState(DistancePhase.VALID if beam_on_target else DistancePhase.LOST,
                          math.nan)
    if not beam_on_target:
        return MeterState(DistancePhase.LOST, math.nan)
    if phase == DistancePhase.LOST and params.mode != 'ifm':
        phase, until_s = DistancePhase.ACQUIRING, tau_s + params.adm_acquisition_time_s
    if phase == DistancePhase.ACQUIRING and tau_s >= until_s:
        return MeterState(DistancePhase.VALID, math.nan)
    return MeterState(phase, until_s)


class DistanceMeter:
    """The tracker's distance meter in one of :data:`DISTANCE_MODES`.

    Parameters
    ----------
    params : DistanceModeParams
        Mode, ADM accuracy, acquisition and homing times.
    rng : numpy.random.Generator
        Source of the ADM noise.
    """

    def __init__(self, params: DistanceModeParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self.state = MeterState(DistancePhase.VALID, math.nan)
        self.ifm_offset_m = 0.0

    @property
    def phase(self) -> DistancePhase:
        return self.state.phase

    def _adm_reading_m(self, optical_distance_m: float) -> float:
        return optical_distance_m + float(self._rng.normal(
            0.0, adm_sigma_m(self.params, optical_distance_m)))

    def update(self, tau_s: float, beam_on_target: bool, ifm_reading_m: float,
               optical_distance_m: float, group_distance_m: float) -> float:
        """The distance of the sample at ``tau_s`` [m], NaN while it is not valid.

        Parameters
        ----------
        tau_s : float
            Scenario time of the sample [s]; samples come in time order.
        beam_on_target : bool
            The beam is locked on the SMR.
        ifm_reading_m : float
            The IFM count converted to metres (noise and resolution included).
        optical_distance_m : float
            The optical distance ``L·n/n0`` on the IFM's scale [m] (where the IFM is set).
        group_distance_m : float
            The group optical distance ``L·n_g/n0_g`` an ``adm`` tracker reads [m].
        """
        before = self.state.phase
        self.state = next_state(self.state, self.params, tau_s, beam_on_target)
        if self.state.phase != DistancePhase.VALID:
            return math.nan
        if before != DistancePhase.VALID and self.params.mode != 'adm':
            # The IFM is set where it stands: to the home nest's distance after homing (the
            # SMR's true optical distance here), else to the ADM reading.
            set_to = optical_distance_m if before == DistancePhase.HOMING \
                else self._adm_reading_m(optical_distance_m)
            self.ifm_offset_m = set_to - ifm_reading_m
        if self.params.mode == 'adm':
            return self._adm_reading_m(group_distance_m)
        return ifm_reading_m + self.ifm_offset_m

    def request_homing(self, tau_s: float) -> bool:
        """Start the homing procedure at ``tau_s``; False in ``adm`` mode (nothing to home)."""
        if self.params.mode == 'adm':
            return False
        self.state = MeterState(DistancePhase.HOMING, tau_s + self.params.homing_time_s)
        return True
