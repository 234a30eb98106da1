"""Gains files: the certified output of an LMI tool, read by a controller (DESIGN.md section 7).

One YAML file per run, shared by every control law of the project (both papers). Layout
(``format_version: 1``; every key is required, ``measurement_delay`` may be null)::

    format_version: 1
    law: delay_based                 # the control law the gains are for
    model: motor_joints              # the plant model they were designed on
    joint_names: [joint1, joint2]    # joint count and order of every per-joint vector
    delay: 0.1                       # s, the delay the gains are designed for (Gomez: the
                                     #    intentional h; Bahrami-Namvar: the measurement delay d)
    measurement_delay: null          # s, optional extra measurement delay assumed by the design
    design: {sigma: 0.2, ...}        # design parameters (free-form, YAML-plain values)
    matrices:                        # name -> {shape: [...], data: [row-major floats]}
      k1: {shape: [2], data: [3.0, 215.0]}
    scalars: {h: 0.1, ...}           # name -> finite number
    solver: {name: CLARABEL, status: optimal, seconds: 0.04}   # extra keys allowed
    certificate:                     # name -> largest eigenvalue of an LMI that must be < 0,
      lmi9_joint1: -0.388            #    recomputed in numpy from the returned variables
      ok: true

:func:`write_gains` validates before writing (so a file it writes always reads back) and
:func:`read_gains` validates again and refuses a file that does not fit the caller's scenario,
raising :class:`~delay_tools.errors.GainsFileError` whose message names the field and both
values. Floats are written with ``repr`` precision, so a round trip is bit-exact. Files are
written deterministically (no time stamps): the same content gives the same ``sha256``.

This module depends on numpy, PyYAML and ``errors`` only, so it can move to another package.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from delay_plant.config_yaml import load_yaml_text, read_config_bytes

from .errors import GainsFileError

__all__ = ['FORMAT_VERSION', 'GainsFile', 'read_gains', 'write_gains']

FORMAT_VERSION = 1

_FIELDS = ('format_version', 'law', 'model', 'joint_names', 'delay', 'measurement_delay',
           'design', 'matrices', 'scalars', 'solver', 'certificate')
_SOLVER_KEYS = ('name', 'status', 'seconds')


@dataclass(frozen=True)
class GainsFile:
    """A validated gains file (read-only: mappings are proxies, arrays are not writeable).

    Attributes:
        path: where it was read from (or written to).
        format_version: always 1 here.
        law, model: names of the control law and the plant model.
        joint_names: joint names in the order of every per-joint vector.
        delay: s, the delay the gains were designed for.
        measurement_delay: s, or None when the design assumes none.
        design: design parameters.
        matrices: name -> float64 array of the stored shape.
        scalars: name -> float.
        solver: at least ``name`` (str), ``status`` (str), ``seconds`` (float, s).
        certificate: name -> largest eigenvalue of each LMI (< 0 holds) and ``ok`` (bool).
        sha256: hex SHA-256 of the file's bytes (for the run manifest).
    """

    path: Path
    format_version: int
    law: str
    model: str
    joint_names: tuple[str, ...]
    delay: float
    measurement_delay: float | None
    design: Mapping[str, Any]
    matrices: Mapping[str, NDArray[np.float64]]
    scalars: Mapping[str, float]
    solver: Mapping[str, Any]
    certificate: Mapping[str, Any]
    sha256: str = field(repr=False)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    def matrix(self, name: str) -> NDArray[np.float64]:
        """A copy of the matrix ``name`` (float64, the stored shape).

        Raises:
            GainsFileError: no such matrix (the message lists the stored ones).
        """
        try:
            return np.array(self.matrices[name], dtype=np.float64, copy=True)
        except KeyError:
            raise GainsFileError(f'{self.path}: matrices.{name}: not in the file; it has '
                                 f'{sorted(self.matrices)}') from None

    def scalar(self, name: str) -> float:
        """The scalar ``name``.

        Raises:
            GainsFileError: no such scalar (the message lists the stored ones).
        """
        try:
            return float(self.scalars[name])
        except KeyError:
            raise GainsFileError(f'{self.path}: scalars.{name}: not in the file; it has '
                                 f'{sorted(self.scalars)}') from None


# ---------------------------------------------------------------------------------- helpers


def _fail(where: object, key: str, message: str) -> GainsFileError:
    return GainsFileError(f'{where}: {key}: {message}')


def _number(where: object, key: str, value: object, *, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _fail(where, key, f'must be a number, got {value!r}')
    x = float(value)
    if not math.isfinite(x):
        raise _fail(where, key, f'must be finite, got {value!r}')
    if nonneg and x < 0:
        raise _fail(where, key, f'must be >= 0, got {value!r}')
    return x


def _name(where: object, key: str, value: object) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail(where, key, f'must be a non-empty string, got {value!r}')
    return value


def _mapping(where: object, key: str, value: object) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(where, key, f'must be a mapping, got {type(value).__name__}')
    for k in value:
        if not isinstance(k, str):
            raise _fail(where, key, f'keys must be strings, got {k!r}')
    return value


def _plain(where: object, key: str, value: Any) -> Any:
    """``value`` as YAML-plain Python (numpy scalars/arrays converted; nothing else allowed)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if not math.isfinite(x):
            raise _fail(where, key, f'must be finite, got {value!r}')
        return x
    if isinstance(value, np.ndarray):
        return _plain(where, key, value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(where, f'{key}[{i}]', v) for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return {str(_name(where, f'{key} key', k)): _plain(where, f'{key}.{k}', v)
                for k, v in value.items()}
    raise _fail(where, key, f'unsupported value type {type(value).__name__} ({value!r})')


def _joint_names(where: object, value: object) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise _fail(where, 'joint_names', f'must be a non-empty list of strings, got {value!r}')
    names = tuple(_name(where, f'joint_names[{i}]', v) for i, v in enumerate(value))
    if len(set(names)) != len(names):
        raise _fail(where, 'joint_names', f'must be unique, got {list(names)}')
    return names


def _matrix_entry(where: object, name: str, entry: object) -> NDArray[np.float64]:
    key = f'matrices.{name}'
    entry = _mapping(where, key, entry)
    if set(entry) != {'shape', 'data'}:
        raise _fail(where, key, f'must have exactly the keys shape and data, got {sorted(entry)}')
    shape = entry['shape']
    if not isinstance(shape, (list, tuple)) or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape):
        raise _fail(where, f'{key}.shape', f'must be a list of integers >= 0, got {shape!r}')
    data = entry['data']
    if not isinstance(data, (list, tuple)):
        raise _fail(where, f'{key}.data', f'must be a list of numbers, got {type(data).__name__}')
    size = int(np.prod(shape)) if shape else 1
    if len(data) != size:
        raise _fail(where, f'{key}.data', f'has {len(data)} values, shape {list(shape)} needs '
                    f'{size}')
    values = [_number(where, f'{key}.data[{i}]', v) for i, v in enumerate(data)]
    arr = np.array(values, dtype=np.float64).reshape(tuple(shape))
    arr.setflags(write=False)
    return arr


def _certificate(where: object, value: object, *, require_ok: bool) -> dict[str, Any]:
    cert = _mapping(where, 'certificate', value)
    if 'ok' not in cert:
        raise _fail(where, 'certificate.ok', 'missing')
    ok = cert['ok']
    if not isinstance(ok, bool):
        raise _fail(where, 'certificate.ok', f'must be true or false, got {ok!r}')
    out: dict[str, Any] = {}
    for k, v in cert.items():
        if k != 'ok':
            out[k] = _number(where, f'certificate.{k}', v)
    if len(out) == 0:
        raise _fail(where, 'certificate', 'names no LMI (needs at least one name -> largest '
                    'eigenvalue besides ok)')
    failing = {k: v for k, v in out.items() if not v < 0}
    if ok and failing:
        raise _fail(where, 'certificate.ok', f'is true but these LMIs are not < 0: {failing}')
    if require_ok and not ok:
        detail = f' (not < 0: {failing})' if failing else ''
        raise _fail(where, 'certificate.ok', f'is false: the gains are not certified{detail}')
    out['ok'] = ok
    return out


def _solver(where: object, value: object) -> dict[str, Any]:
    solver = dict(_plain(where, 'solver', _mapping(where, 'solver', value)))
    for k in _SOLVER_KEYS:
        if k not in solver:
            raise _fail(where, f'solver.{k}', 'missing')
    _name(where, 'solver.name', solver['name'])
    _name(where, 'solver.status', solver['status'])
    solver['seconds'] = _number(where, 'solver.seconds', solver['seconds'], nonneg=True)
    return solver


def _validate(where: object, doc: object, *, require_ok: bool) -> dict[str, Any]:
    """Checked, normalised copy of a gains document (raises GainsFileError naming the field)."""
    doc = _mapping(where, 'file', doc)
    missing = [k for k in _FIELDS if k not in doc]
    if missing:
        raise _fail(where, missing[0], f'missing (required fields: {", ".join(_FIELDS)})')
    unknown = sorted(set(doc) - set(_FIELDS))
    if unknown:
        raise _fail(where, unknown[0], f'unknown field (known: {", ".join(_FIELDS)})')
    version = doc['format_version']
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise _fail(where, 'format_version', f'file has {version!r}, this reader supports '
                    f'{FORMAT_VERSION}')
    out: dict[str, Any] = {'format_version': FORMAT_VERSION,
                           'law': _name(where, 'law', doc['law']),
                           'model': _name(where, 'model', doc['model']),
                           'joint_names': _joint_names(where, doc['joint_names']),
                           'delay': _number(where, 'delay', doc['delay'], nonneg=True)}
    md = doc['measurement_delay']
    out['measurement_delay'] = None if md is None else _number(where, 'measurement_delay', md,
                                                              nonneg=True)
    out['design'] = _plain(where, 'design', _mapping(where, 'design', doc['design']))
    out['matrices'] = {k: _matrix_entry(where, k, v)
                       for k, v in _mapping(where, 'matrices', doc['matrices']).items()}
    out['scalars'] = {k: _number(where, f'scalars.{k}', v)
                      for k, v in _mapping(where, 'scalars', doc['scalars']).items()}
    out['solver'] = _solver(where, doc['solver'])
    out['certificate'] = _certificate(where, doc['certificate'], require_ok=require_ok)
    return out


def _document(v: Mapping[str, Any]) -> dict[str, Any]:
    """The YAML document of validated contents (matrices as shape + row-major data)."""
    return {
        'format_version': v['format_version'], 'law': v['law'], 'model': v['model'],
        'joint_names': list(v['joint_names']), 'delay': v['delay'],
        'measurement_delay': v['measurement_delay'], 'design': v['design'],
        'matrices': {k: {'shape': list(a.shape), 'data': [float(x) for x in a.ravel(order='C')]}
                     for k, a in v['matrices'].items()},
        'scalars': v['scalars'], 'solver': v['solver'], 'certificate': v['certificate'],
    }


class _Dumper(yaml.SafeDumper):
    """Block style for mappings, flow style for the lists of numbers/names."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(x, (list, dict)) for x in data)
    return dumper.represent_sequence('tag:yaml.org,2002:seq', data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def _build(path: Path, raw: bytes, *, require_ok: bool) -> GainsFile:
    doc = load_yaml_text(raw, error=GainsFileError, where=f'{path}: file')
    v = _validate(path, doc, require_ok=require_ok)
    return GainsFile(
        path=path, format_version=v['format_version'], law=v['law'], model=v['model'],
        joint_names=v['joint_names'], delay=v['delay'], measurement_delay=v['measurement_delay'],
        design=MappingProxyType(v['design']), matrices=MappingProxyType(v['matrices']),
        scalars=MappingProxyType(v['scalars']), solver=MappingProxyType(v['solver']),
        certificate=MappingProxyType(v['certificate']), sha256=hashlib.sha256(raw).hexdigest())


# ---------------------------------------------------------------------------------- public


def write_gains(
    path: str | os.PathLike[str], *, law: str, model: str, joint_names: Sequence[str],
    delay: float, design: Mapping[str, Any], matrices: Mapping[str, ArrayLike],
    scalars: Mapping[str, float], solver: Mapping[str, Any], certificate: Mapping[str, Any],
    measurement_delay: float | None = None, overwrite: bool = False,
) -> GainsFile:
    """Validate and write a gains file (YAML, ``format_version: 1``); atomic (temp + rename).

    Args:
        path: file to create.
        law: control-law name (e.g. 'delay_based', 'lmi_nonminimal').
        model: plant-model name (e.g. 'motor_joints', 'arm2dof').
        joint_names: the model's joint names, in the order of every per-joint vector.
        delay: s (>= 0), the delay the gains are designed for (Gomez: the intentional h).
        design: design parameters (YAML-plain values; numpy scalars/arrays are converted).
        matrices: name -> array of any shape (stored as shape + row-major data, float64).
        scalars: name -> finite number.
        solver: ``name`` (str), ``status`` (str), ``seconds`` (float, s); extra keys allowed.
        certificate: name -> largest eigenvalue (numpy) of each LMI that must be < 0, and
            ``ok`` (bool); ``ok: true`` with an eigenvalue >= 0 is refused. A file with
            ``ok: false`` can be written (it records a failed design) but :func:`read_gains`
            refuses it.
        measurement_delay: s (>= 0) or None.
        overwrite: replace an existing file (default: refuse).

    Returns:
        The file as :func:`read_gains` would return it (with its sha256).

    Raises:
        GainsFileError: a bad field (the message names it) or the file exists / cannot be
            written.
    """
    path = Path(path)
    where = path
    if not isinstance(matrices, Mapping):
        raise _fail(where, 'matrices', f'must be a mapping, got {type(matrices).__name__}')
    mats: dict[str, Any] = {}
    for k, a in matrices.items():
        try:
            arr = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError):
            raise _fail(where, f'matrices.{k}', f'must be a numeric array, got {a!r}') from None
        mats[str(k)] = {'shape': list(arr.shape), 'data': arr.ravel(order='C').tolist()}
    doc = {
        'format_version': FORMAT_VERSION, 'law': law, 'model': model,
        'joint_names': list(joint_names) if isinstance(joint_names, (list, tuple)) else joint_names,
        'delay': delay, 'measurement_delay': measurement_delay,
        'design': design, 'matrices': mats,
        'scalars': dict(scalars) if isinstance(scalars, Mapping) else scalars,
        'solver': solver, 'certificate': certificate,
    }
    validated = _validate(where, doc, require_ok=False)
    text = ('# delay-loop gains file (format_version 1): see delay_controller/gains.py\n'
            + yaml.dump(_document(validated), Dumper=_Dumper, sort_keys=False,
                        default_flow_style=False, allow_unicode=True, width=100))
    raw = text.encode('utf-8')
    _build(path, raw, require_ok=False)          # what we write must read back
    if path.exists() and not overwrite:
        raise GainsFileError(f'{path}: path: exists; pass overwrite=True (--overwrite) to '
                             'replace it')
    parent = path.parent if str(path.parent) else Path('.')
    if not parent.is_dir():
        raise GainsFileError(f'{path}: path: directory {parent} does not exist')
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=parent)
    try:
        with os.fdopen(fd, 'wb') as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        if overwrite:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)                   # atomic, fails if path appeared meanwhile
            os.unlink(tmp)
    except FileExistsError:
        os.unlink(tmp)
        raise GainsFileError(f'{path}: path: exists; pass overwrite=True (--overwrite) to '
                             'replace it') from None
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise GainsFileError(f'{path}: path: cannot write ({exc})') from None
    return _build(path, raw, require_ok=False)


def read_gains(
    path: str | os.PathLike[str], *, law: str | None = None, model: str | None = None,
    joint_names: Sequence[str] | None = None, delay: float | None = None,
    measurement_delay: float | None = None, delay_tol: float = 1e-9,
) -> GainsFile:
    """Read and validate a gains file and check that it fits the caller's scenario.

    Args:
        path: the YAML file.
        law, model: required law / model names (None: not checked).
        joint_names: the scenario's joint names; the count is checked first, then the names
            and their order (None: not checked).
        delay: the scenario's design delay, s (Gomez: h); |file - expected| <= delay_tol.
        measurement_delay: the scenario's measurement delay, s (None: not checked); a file
            without one does not fit an expected value.
        delay_tol: absolute tolerance of the delay comparisons, s.

    Returns:
        The :class:`GainsFile` (with the sha256 of the bytes that were parsed).

    Raises:
        GainsFileError: missing / unreadable / not YAML, a field missing or malformed (wrong
            shape, non-finite data), the certificate not ok, or a mismatch with the
            scenario; the message names the field and gives both values.
    """
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise GainsFileError(f'{path}: path: gains file not found')
    # bounded size, no directories (delay_plant.config_yaml: the one configuration reader)
    raw = read_config_bytes(path, error=GainsFileError, what=f'{path}: path: cannot read: gains file')
    g = _build(path, raw, require_ok=True)
    if law is not None and g.law != law:
        raise _fail(path, 'law', f'file has {g.law!r}, expected {law!r}')
    if model is not None and g.model != model:
        raise _fail(path, 'model', f'file has {g.model!r}, expected {model!r}')
    if joint_names is not None:
        expected = tuple(joint_names)
        if len(expected) != g.n_joints:
            raise _fail(path, 'joint_names', f'joint count: file has {g.n_joints} '
                        f'{list(g.joint_names)}, expected {len(expected)} {list(expected)}')
        if expected != g.joint_names:
            raise _fail(path, 'joint_names', f'file has {list(g.joint_names)}, expected '
                        f'{list(expected)}')
    tol = float(delay_tol)
    if delay is not None and not abs(g.delay - float(delay)) <= tol:
        raise _fail(path, 'delay', f'file has {g.delay!r} s, expected {float(delay)!r} s '
                    f'(tolerance {tol:g} s)')
    if measurement_delay is not None:
        if g.measurement_delay is None:
            raise _fail(path, 'measurement_delay', f'file has none, expected '
                        f'{float(measurement_delay)!r} s')
        if not abs(g.measurement_delay - float(measurement_delay)) <= tol:
            raise _fail(path, 'measurement_delay', f'file has {g.measurement_delay!r} s, '
                        f'expected {float(measurement_delay)!r} s (tolerance {tol:g} s)')
    return g
