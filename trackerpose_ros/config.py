"""The rig configuration: a ROS 2 params file with a shared section and one section per node.

``config/rig.yaml`` is read by the orchestrator and, merged, handed to every node with
``--params-file``::

    /**:                       # shared by every node: seed, trigger_rate_hz, start_time_s, ...
      ros__parameters:
        seed: 42
        robot:                 # nested mappings are dotted ROS names: robot.dh_a_m
          dh_a_m: [0.0, 0.3]
    tracker_head:              # a node is part of the rig iff it has a section
      ros__parameters: {...}
      restart: on-failure      # orchestrator keys sit beside ros__parameters (ORCHESTRATOR_KEYS)

In memory a config is a plain dict: section name (``'/**'`` or a node name without the leading
slash) to a dict with ``'ros__parameters'`` (nested, dotted keys expanded) and any orchestrator
keys. Functions here never modify their arguments; they return new dicts.

Merge rules (:func:`deep_merge`, used for scenarios and ``--set``):

1. mappings merge key by key, recursively; a dotted key is the same as the nested one
   (``robot.dh_a_m: x`` is ``robot: {dh_a_m: x}``);
2. any other value (scalar or list) replaces the base value whole; lists are not concatenated;
3. an integer replacing a float (or a list of integers replacing a list of floats) becomes a float,
   since ROS types a parameter by its YAML spelling and rejects ``5`` for a double;
4. ``null`` deletes the key; a section set to ``null`` removes that node from the rig;
5. a mapping replacing a non-mapping, or the reverse, is an error naming the key.

YAML is read with YAML 1.2 floats (``1e-3`` is a number, as rcl reads it, not a string).
:func:`write_params_file` leaves out orchestrator keys and empty lists and mappings (rcl reads
``[]`` as "not set", which would un-declare the node's default).
"""

from __future__ import annotations

import contextlib
import copy
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

SHARED = '/**'
PARAMS = 'ros__parameters'
ALL = 'all'
# Keys of a section that the orchestrator reads itself; never written to the params file.
ORCHESTRATOR_KEYS = ('command', 'restart', 'restart_limit', 'restart_backoff_s',
                     'samples_trigger', 'lockstep_output')
PACKAGE = 'trackerpose_ros'


class ParameterError(ValueError):
    """A bad value or unknown name of a parameter, set in ``section`` under one of ``names``
    (dotted); :func:`locate` tells which input set it."""

    def __init__(self, message: str, section: str, names: Iterable[str]) -> None:
        super().__init__(message)
        self.section = section
        self.names = tuple(names)


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-3`` and ``5E+2`` as floats (YAML 1.2, like rcl)."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


def parse_yaml(text: str) -> Any:
    """Parse YAML text with the rig's loader (YAML 1.2 floats)."""
    return yaml.load(text, Loader=_Loader)


def yaml_error_position(exc: yaml.YAMLError) -> str | None:
    """``'line N, column M: problem'`` of a YAML syntax error, None if it has no position."""
    mark = getattr(exc, 'problem_mark', None)
    if mark is None:
        return None
    return f'line {mark.line + 1}, column {mark.column + 1}: {exc.problem}'


def read_yaml_file(path: Path, what: str, unreadable: type[Exception] = ValueError) -> Any:
    """The YAML document in ``path``; ``unreadable`` (the file cannot be read) or ``ValueError``
    (invalid YAML: ``PATH, line N, column M: problem``) naming ``what`` and the path."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise unreadable(f'cannot read {what} {path}: {exc.strerror}') from None
    try:
        return parse_yaml(text)
    except yaml.YAMLError as exc:
        where = yaml_error_position(exc)
        raise ValueError(f'{path}, {where}' if where else f'{path}: invalid YAML: {exc}') \
            from None


def config_dir() -> Path:
    """The directory holding ``rig.yaml`` and ``scenarios/``.

    A source checkout's ``config/`` next to the package wins; otherwise the ament share directory
    ``share/trackerpose_ros/config`` of a colcon (or pip) install.
    """
    checkout = Path(__file__).resolve().parent.parent / 'config'
    searched = [checkout]
    if (checkout / 'rig.yaml').is_file():
        return checkout
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        pass
    else:
        try:
            share = Path(get_package_share_directory(PACKAGE)) / 'config'
        except PackageNotFoundError:
            pass
        else:
            searched.append(share)
            if (share / 'rig.yaml').is_file():
                return share
    raise FileNotFoundError('no rig.yaml found; searched ' + ', '.join(map(str, searched)))


def default_config_path() -> Path:
    """``rig.yaml`` in :func:`config_dir`."""
    return config_dir() / 'rig.yaml'


def _expand(mapping: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Nested copy of a parameter mapping with dotted keys expanded (``null`` values kept)."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if not isinstance(key, str) or not all(key.split('.')):
            raise ValueError(f'{where}: parameter names must be non-empty strings, got {key!r}')
        if isinstance(value, Mapping):
            value = _expand(value, f'{where}.{key}')
        for part in reversed(key.split('.')):
            value = {part: value}
        out = _merge(out, value, where, delete=False)
    return out


def _normalise(data: Any, source: str) -> dict[str, dict[str, Any]]:
    """Check the params-file structure and bring it to the in-memory form."""
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ValueError(f'{source}: expected a mapping of sections, got {type(data).__name__}')
    out: dict[str, dict[str, Any]] = {}
    for raw_name, section in data.items():
        name = str(raw_name)
        if name != SHARED:
            name = name.removeprefix('/')
            if not name or '/' in name or '*' in name:
                raise ValueError(f'{source}: section {raw_name!r} must be /** or a node name')
        if section is None:
            out[name] = None
            continue
        if not isinstance(section, Mapping):
            raise ValueError(f'{source}: section {raw_name!r} must be a mapping')
        unknown = sorted(set(section) - {PARAMS, *ORCHESTRATOR_KEYS})
        if unknown:
            raise ValueError(f'{source}: unknown key(s) {", ".join(map(str, unknown))} in section '
                             f'{raw_name!r}; allowed: {PARAMS}, {", ".join(ORCHESTRATOR_KEYS)}')
        params = section.get(PARAMS) or {}
        if not isinstance(params, Mapping):
            raise ValueError(f'{source}: {raw_name}.{PARAMS} must be a mapping')
        entry = {k: copy.deepcopy(v) for k, v in section.items() if k != PARAMS}
        entry[PARAMS] = _expand(params, f'{source}: {name}')
        out[name] = entry
    return out


def parse_sections(data: Any, source: str) -> dict[str, dict[str, Any]]:
    """The sections of a parsed params file (``ValueError`` naming ``source`` for a bad one)."""
    return deep_merge({}, _normalise(data, source))


def load_rig_config(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a rig config (ROS 2 params-file format) into the in-memory form; ``ValueError``
    naming the file if it has no node section."""
    path = Path(path)
    data = read_yaml_file(path, 'rig config', unreadable=FileNotFoundError)
    config = parse_sections(data, str(path))
    if not node_names(config):
        raise ValueError(f'{path}: the rig config has no node sections (a node is part of the '
                         f'rig iff it has a section; {SHARED} alone starts nothing)')
    return config


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _keep_float(base: Any, value: Any) -> Any:
    """Rule 3: integers overriding floats become floats."""
    if isinstance(base, float) and _is_int(value):
        return float(value)
    if isinstance(base, list) and isinstance(value, list) and base \
            and all(isinstance(b, float) for b in base) and all(_is_int(v) for v in value):
        return [float(v) for v in value]
    return value


def _merge(base: Mapping[str, Any], overlay: Mapping[str, Any], where: str,
           delete: bool) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for key, value in overlay.items():
        label = f'{where}.{key}' if where else str(key)
        old = out.get(key)
        if value is None and delete:
            out.pop(key, None)
        elif old is None:
            out[key] = _merge({}, value, label, delete) if isinstance(value, Mapping) \
                else copy.deepcopy(value)
        elif isinstance(old, Mapping) != isinstance(value, Mapping):
            kinds = ['a mapping' if isinstance(v, Mapping) else 'a value' for v in (old, value)]
            raise ValueError(f'{label}: cannot replace {kinds[0]} by {kinds[1]}')
        elif isinstance(value, Mapping):
            out[key] = _merge(old, value, label, delete)
        else:
            out[key] = _keep_float(old, copy.deepcopy(value))
    return out


def deep_merge(base: Mapping[str, Any], overlay: Mapping[str, Any],
               where: str = '') -> dict[str, Any]:
    """Merge ``overlay`` over ``base`` by the rules in the module docstring; a new dict."""
    return _merge(base, overlay, where, delete=True)


def merge_config(config: Mapping[str, Any], overlay: Mapping[str, Any],
                 source: str = 'overlay') -> dict[str, dict[str, Any]]:
    """Merge a config-shaped mapping (params-file sections, as in a scenario) over ``config``."""
    return deep_merge(config, _normalise(overlay, source))


def scenario_dirs(config_path: str | Path | None = None) -> list[Path]:
    """Where scenarios are looked up: next to ``config_path`` first, then :func:`config_dir`."""
    dirs = []
    if config_path is not None:
        dirs.append(Path(config_path).resolve().parent / 'scenarios')
    with contextlib.suppress(FileNotFoundError):
        dirs.append(config_dir() / 'scenarios')
    return list(dict.fromkeys(dirs))


def list_scenarios(config_path: str | Path | None = None) -> list[str]:
    """Names of the scenarios (``scenarios/NAME.yaml``) found by :func:`scenario_dirs`."""
    names = {p.stem for d in scenario_dirs(config_path) if d.is_dir() for p in d.glob('*.yaml')}
    return sorted(names)


def scenario_path(name: str, config_path: str | Path | None = None) -> Path:
    """The file of scenario ``name``; ``name`` may also be a path to a ``.yaml`` file."""
    direct = Path(name)
    if direct.suffix in ('.yaml', '.yml') and direct.is_file():
        return direct
    for directory in scenario_dirs(config_path):
        candidate = directory / f'{name}.yaml'
        if candidate.is_file():
            return candidate
    known = ', '.join(list_scenarios(config_path)) or 'none'
    raise ValueError(f'unknown scenario {name!r}; available: {known}')


def apply_scenario(config: Mapping[str, Any], name: str,
                   config_path: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """Merge scenario ``name`` (same format as ``rig.yaml``) over ``config``."""
    path = scenario_path(name, config_path)
    return merge_config(config, read_yaml_file(path, 'scenario') or {}, str(path))


def _set_value(item: str, text: str) -> Any:
    try:
        value = parse_yaml(text)
    except yaml.YAMLError:
        raise ValueError(f'--set {item!r}: the value is not valid YAML') from None
    scalar = (bool, int, float, str)
    if isinstance(value, list) and all(isinstance(v, scalar) for v in value):
        return value
    if not isinstance(value, scalar):
        raise ValueError(f'--set {item!r}: the value must be a scalar or a list of scalars')
    return value


def _split_set_item(item: str) -> tuple[str, str, list[str], str]:
    """``'node.param=value'`` as (node, section, parameter path, value text)."""
    lhs, sep, text = item.partition('=')
    node, dot, name = lhs.strip().partition('.')
    parts = name.split('.')
    if not sep or not dot or not node or not all(parts):
        raise ValueError(f'--set {item!r}: expected NODE.PARAM=VALUE '
                         f'(NODE a node of the rig or "{ALL}", PARAM possibly dotted)')
    return node, SHARED if node == ALL else node, parts, text


def parse_set_item(item: str, nodes: Iterable[str]) -> tuple[str, list[str], Any]:
    """Split ``'node.param=value'`` into (section, parameter path, value)."""
    node, section, parts, text = _split_set_item(item)
    known = list(nodes)
    if section not in known:
        names = ', '.join(n for n in known if n != SHARED)
        raise ValueError(f'--set {item!r}: node {node!r} is not in the rig config; '
                         f'nodes: {names}, or "{ALL}" for every node')
    return section, parts, _set_value(item, text.strip())


def apply_set(config: Mapping[str, Any], items: Iterable[str]) -> dict[str, dict[str, Any]]:
    """Apply ``--set node.param=value`` items in order (``all.param`` sets the ``/**`` section)."""
    out = copy.deepcopy(dict(config))
    out.setdefault(SHARED, {PARAMS: {}})
    for item in items:
        section, parts, value = parse_set_item(item, out)
        for part in reversed(parts):
            value = {part: value}
        out[section] = deep_merge(out[section], {PARAMS: value}, section)
    return out


def get_param(config: Mapping[str, Any], section: str, name: str) -> Any:
    """The value of dotted parameter ``name`` in ``section``; ``KeyError`` if it is not set."""
    value = config[section][PARAMS]
    for part in name.split('.'):
        if not isinstance(value, Mapping):
            raise KeyError(name)
        value = value[part]
    return value


def _sets(config: Mapping[str, Any], section: str, name: str) -> bool:
    """Whether ``config`` gives dotted parameter ``name`` of ``section`` a value."""
    try:
        return get_param(config, section, name) is not None
    except (KeyError, TypeError):  # no such section or parameter, or a section set to null
        return False


def locate(error: ParameterError, config_path: str | Path | None = None,
           scenario: str | None = None, sets: Iterable[str] = ()) -> str:
    """``error`` prefixed with the input of the rig config that set its parameter last: a
    ``--set`` item, the scenario file or the config file (as ``trackerpose rig`` merges them).

    The message alone if none of them did (a value the orchestrator wrote itself).
    """
    for item in reversed(list(sets)):
        _, section, parts, _ = _split_set_item(item)
        if section == error.section and '.'.join(parts) in error.names:
            return f'--set {item!r}: {error}'
    path = Path(config_path or default_config_path())
    files = [path, scenario_path(scenario, path)] if scenario else [path]
    for file in reversed(files):
        layer = _normalise(read_yaml_file(file, 'rig config'), str(file))
        if any(_sets(layer, error.section, name) for name in error.names):
            return f'{file}: {error}'
    return str(error)


def node_names(config: Mapping[str, Any]) -> list[str]:
    """The nodes of the rig: every section except ``/**``, in file order."""
    return [name for name in config if name != SHARED]


def _prune(params: Mapping[str, Any]) -> dict[str, Any]:
    """Drop empty lists and mappings: rcl reads ``[]`` as 'not set', which un-declares."""
    out = {}
    for key, value in params.items():
        if isinstance(value, Mapping):
            value = _prune(value)
        if value == [] or value == {}:
            continue
        out[key] = value
    return out


def params_document(config: Mapping[str, Any]) -> dict[str, Any]:
    """The params-file mapping of ``config`` (only ``ros__parameters``, node names with a slash).

    Orchestrator keys are left out, and so are empty lists and empty mappings (rcl reads an
    empty list as 'parameter not set', so the node's default applies instead).
    """
    doc = {}
    for name, section in config.items():
        params = _prune(section.get(PARAMS, {}))
        if params:
            doc[name if name == SHARED else f'/{name}'] = {PARAMS: params}
    return doc


def write_params_file(config: Mapping[str, Any], path: str | Path) -> Path:
    """Write the merged params file handed to every node with ``--params-file``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(params_document(config), sort_keys=False, default_flow_style=None,
                          width=100)
    path.write_text(text)
    return path
