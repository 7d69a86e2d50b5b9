"""Parameter dataclasses: one declaration feeds validation, ROS parameters and the offline runner.

A block's parameters are a frozen dataclass whose fields are made with :func:`param`. The field's
metadata carries the unit, a description, the allowed range, a fixed tuple length or a set of
choices. :func:`validate` (called from ``__post_init__``) checks every field against it and raises
``ValueError`` naming the field, its unit and the allowed values. The ROS adapter
(``trackerpose_ros.nodes.params``) turns the same metadata into ``ParameterDescriptor`` objects, and
:func:`from_mapping` builds the dataclass from a YAML mapping for the offline runner.

No ROS imports here.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

_MISSING = dataclasses.MISSING


def closest_names(name: str, candidates: Sequence[str], n: int = 3) -> list[str]:
    """Up to ``n`` of ``candidates`` a misspelt ``name`` most likely meant: the close matches
    (``difflib``), else those that ``name`` begins (``pid.kp`` → ``pid.kp_v_per_rad``)."""
    return difflib.get_close_matches(name, candidates, n=n) or [
        c for c in candidates if c.startswith(name)][:n]


def param(default: Any, description: str, unit: str = '', low: float | None = None,
          high: float | None = None, length: int | None = None,
          choices: Sequence[str] | None = None, read_only: bool = False,
          element: type | None = None) -> Any:
    """Declare a dataclass field with the metadata used for validation and ROS parameters.

    Parameters
    ----------
    default : value
        Default value. Sequences are stored as tuples (dataclasses stay hashable and frozen).
    description : str
        One line for humans; shown in the ROS ``ParameterDescriptor``.
    unit : str
        SI unit of the value (``'m'``, ``'rad'``, ``'Hz'``); empty for dimensionless.
    low, high : float, optional
        Inclusive range for scalars, or for every element of a sequence.
    length : int, optional
        Required length of a sequence value.
    choices : sequence of str, optional
        Allowed values of a string field.
    read_only : bool
        Structural parameter that cannot change while a node runs.
    element : type, optional
        Element type of a sequence whose default is empty (``float`` or ``str``); otherwise
        taken from the default's first element.
    """
    if isinstance(default, list):
        default = tuple(default)
    if isinstance(default, tuple) and default and element is None:
        element = type(default[0])
    meta = dict(description=description, unit=unit, low=low, high=high, length=length,
                choices=tuple(choices) if choices is not None else None, read_only=read_only,
                element=element)
    return dataclasses.field(default=default, metadata=meta)


def _describe(name: str, meta: Mapping[str, Any]) -> str:
    unit = f' [{meta["unit"]}]' if meta.get('unit') else ''
    return f'{name}{unit}'


def _check_number(label: str, value: Any, meta: Mapping[str, Any]) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f'{label} must be a number, got {value!r}')
    if not math.isfinite(float(value)):
        raise ValueError(f'{label} must be finite, got {value!r}')
    low, high = meta.get('low'), meta.get('high')
    if (low is not None and value < low) or (high is not None and value > high):
        lo = '-inf' if low is None else f'{low:g}'
        hi = 'inf' if high is None else f'{high:g}'
        raise ValueError(f'{label} = {value!r} is outside the allowed range [{lo}, {hi}]')


def validate(instance: Any) -> None:
    """Check every field of a :func:`param` dataclass; raise ``ValueError`` naming the field."""
    for f in dataclasses.fields(instance):
        meta = f.metadata
        if 'description' not in meta:
            continue
        value = getattr(instance, f.name)
        label = _describe(f.name, meta)
        choices = meta.get('choices')
        if choices is not None:
            if value not in choices:
                raise ValueError(f'{label} = {value!r} is not one of {", ".join(choices)}')
            continue
        if isinstance(f.default, str):
            if not isinstance(value, str):
                raise ValueError(f'{label} must be a string, got {value!r}')
            continue
        if isinstance(f.default, bool):
            if not isinstance(value, bool):
                raise ValueError(f'{label} must be true or false, got {value!r}')
            continue
        if isinstance(f.default, tuple):
            if isinstance(value, np.ndarray):
                value = value.tolist()
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
                raise ValueError(f'{label} must be a list, got {value!r}')
            if not isinstance(value, tuple):
                # Keep frozen parameter objects hashable (blocks cache on them).
                value = tuple(value)
                object.__setattr__(instance, f.name, value)
            length = meta.get('length')
            if length is not None and len(value) != length:
                raise ValueError(f'{label} must have {length} elements, got {len(value)}')
            if meta.get('element') is str:
                if any(not isinstance(v, str) for v in value):
                    raise ValueError(f'{label} must be a list of strings, got {list(value)}')
                continue
            for i, element in enumerate(value):
                _check_number(f'{label}[{i}]', element, meta)
            continue
        if isinstance(f.default, int) and not isinstance(value, (int, np.integer)):
            raise ValueError(f'{label} must be an integer, got {value!r}')
        _check_number(label, value, meta)


def _coerce(default: Any, value: Any) -> Any:
    """Normalise a value read from YAML or ROS to the field's type (lists become tuples)."""
    if isinstance(default, tuple):
        if isinstance(value, (list, tuple, np.ndarray)):
            return tuple(value)
        return value
    if isinstance(default, float) and isinstance(value, (int, np.integer)) \
            and not isinstance(value, bool):
        return float(value)
    return value


def from_mapping(cls: type, mapping: Mapping[str, Any] | None, context: str = '') -> Any:
    """Build the dataclass ``cls`` from a mapping, rejecting keys it does not know.

    Parameters
    ----------
    cls : dataclass type
        A dataclass made of :func:`param` fields.
    mapping : mapping or None
        Values by field name; missing fields keep their defaults.
    context : str
        Prefix for error messages (e.g. the YAML section), so the user can find the key.
    """
    mapping = dict(mapping or {})
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(mapping) - set(names))
    if unknown:
        where = f' in {context}' if context else ''
        raise ValueError(f'unknown parameter(s){where}: {", ".join(unknown)}; '
                         f'known: {", ".join(sorted(names))}')
    kwargs = {k: _coerce(names[k].default, v) for k, v in mapping.items()}
    try:
        return cls(**kwargs)
    except ValueError as exc:
        if context:
            raise ValueError(f'{context}.{exc}') from None
        raise


def to_mapping(instance: Any) -> dict[str, Any]:
    """The inverse of :func:`from_mapping` (tuples become lists, for YAML)."""
    out = {}
    for f in dataclasses.fields(instance):
        value = getattr(instance, f.name)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def check_shape(name: str, array: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``array`` as a float ndarray, or raise ``ValueError`` naming the matrix.

    ``-1`` in ``shape`` accepts any size along that axis.
    """
    if type(array) is np.ndarray and array.dtype == np.float64 and array.shape == shape:
        return array  # the common case, checked first: blocks call this per trigger
    arr = np.asarray(array, dtype=float)
    ok = arr.ndim == len(shape) and all(
        s in (-1, n) for s, n in zip(shape, arr.shape, strict=False))
    if not ok:
        raise ValueError(f'{name} must have shape {shape}, got {arr.shape}')
    return arr


def check_control_step(error_rad: float, dt_s: float) -> None:
    """``ValueError`` unless a controller update has a positive step and a finite error (a NaN
    error would stay in the controller's state for good)."""
    if not dt_s > 0.0:
        raise ValueError(f'dt_s [s] must be positive, got {dt_s!r}')
    if not math.isfinite(error_rad):
        raise ValueError(f'error_rad [rad] must be finite, got {error_rad!r}')
