"""The calibration file: one YAML mapping with a section per procedure.

::

    trackerpose_calibration:
      sphere: {offset_m: 3.1e-05, uncertainty_m: 4.0e-07, placements: 10}
      coordinates: {elevation_bias_rad: ..., rotation_vector_rad: [...], ...}
      ...

A section's keys are the fields of its dataclass in ``core.compensation`` (``SECTION_TYPES``);
unknown sections or keys are errors naming them. A procedure rewrites only its own section.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from trackerpose_ros.config import read_yaml_file
from trackerpose_ros.core.compensation import SECTION_TYPES, Calibration
from trackerpose_ros.core.params import from_mapping, to_mapping

ROOT = 'trackerpose_calibration'


def calibration_from_mapping(data: object, source: str = 'calibration') -> Calibration:
    """A :class:`Calibration` from the parsed YAML document."""
    if not isinstance(data, dict) or set(data) != {ROOT} or not isinstance(data[ROOT], dict):
        raise ValueError(f'{source}: expected one mapping {ROOT}: {{section: {{...}}}}')
    sections = data[ROOT]
    unknown = sorted(set(sections) - set(SECTION_TYPES))
    if unknown:
        raise ValueError(f'{source}: unknown section(s) {", ".join(unknown)}; known: '
                         f'{", ".join(SECTION_TYPES)}')
    return Calibration(**{name: from_mapping(SECTION_TYPES[name], values, f'{source}: {name}')
                          for name, values in sections.items()})


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file; ``ValueError`` naming the file and key if it is invalid."""
    path = Path(path)
    return calibration_from_mapping(read_yaml_file(path, 'calibration file'), str(path))


def calibration_to_mapping(calibration: Calibration) -> dict:
    """The YAML document of a calibration (sections that are ``None`` are left out)."""
    sections = {}
    for f in dataclasses.fields(calibration):
        section = getattr(calibration, f.name)
        if section is not None:
            sections[f.name] = to_mapping(section)
    return {ROOT: sections}


def save_calibration(path: str | Path, calibration: Calibration) -> Path:
    """Write ``calibration`` to ``path`` (parent directories created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(calibration_to_mapping(calibration), sort_keys=False,
                          default_flow_style=None, width=100)
    path.write_text('# trackerpose calibration (trackerpose calibrate ...); read by the '
                    'environment_compensator node (parameter calibration_file), and by '
                    'ekf_fusion for its uncertainty\n# (trackerpose rig gives it the '
                    "compensator's file).\n" + text)
    return path
