"""Beam occlusion: time windows in which something blocks the line of sight to the SMR."""

from __future__ import annotations

from dataclasses import dataclass

from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class OcclusionParams:
    """Scenario-time windows ``[start_0, end_0, start_1, end_1, ...]`` of a blocked beam."""

    windows_s: tuple = param((), 'flat list of [start, end] pairs of scenario time in which the '
                             'beam is blocked (empty = never)', 's', low=0.0, element=float)

    def __post_init__(self) -> None:
        validate(self)
        w = self.windows_s
        if len(w) % 2 or any(end <= start for start, end in zip(w[::2], w[1::2], strict=True)):
            raise ValueError(f'windows_s [s] must be [start, end] pairs with end > start, got '
                             f'{list(w)}')


def beam_blocked(params: OcclusionParams, tau_s: float) -> bool:
    """True while scenario time ``tau_s`` lies inside an occlusion window."""
    w = params.windows_s
    return any(start <= tau_s < end for start, end in zip(w[::2], w[1::2], strict=True))
