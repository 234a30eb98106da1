"""Gains files (delay_controller.gains): round trip, stable sha256, every refusal names its field."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import yaml

from delay_controller.gains import FORMAT_VERSION, read_gains, write_gains
from delay_tools.errors import GainsFileError

JOINTS = ('joint1', 'joint2')


def contents(**changes: Any) -> dict[str, Any]:
    """Keyword arguments of a valid write_gains call (a Gomez-like file), with changes."""
    base: dict[str, Any] = {
        'law': 'delay_based', 'model': 'motor_joints', 'joint_names': list(JOINTS),
        'delay': 0.1,
        'design': {'sigma': 0.2, 'eps': 1e-7, 'J_m': np.array([1.1407, 4.7142]),
                   'method': 'Theorem 4', 'nested': {'a': [1, 2.5, None, True]}},
        'matrices': {'k1': np.array([3.0, 215.0]), 'k2': [2.0, 53.0],
                     'P_joint1': np.array([[0.843383, 0.2279970001], [0.2279970001, 0.1 + 0.2]]),
                     'scalar_like': np.float64(np.pi), 'empty': np.zeros((0, 3))},
        'scalars': {'h': 0.1, 'sigma': 0.2, 'r_joint1': 0.861813, 'tiny': 1e-300, 'n': 3},
        'solver': {'name': 'CLARABEL', 'status': 'optimal', 'seconds': 0.04,
                   'per_joint': {'joint1': {'status': 'optimal', 'seconds': 0.02}}},
        'certificate': {'lmi9_joint1': -0.388, 'P_positive_joint1': -0.0878, 'ok': True},
    }
    base.update(changes)
    return base


@pytest.fixture
def gains_path(tmp_path: Path) -> Path:
    path = tmp_path / 'gains.yaml'
    write_gains(path, **contents())
    return path


def test_round_trip_is_exact(gains_path: Path) -> None:
    c = contents()
    g = read_gains(gains_path, law='delay_based', model='motor_joints', joint_names=JOINTS,
                   delay=0.1)
    assert g.format_version == FORMAT_VERSION == 1
    assert (g.law, g.model, g.joint_names, g.delay) == ('delay_based', 'motor_joints', JOINTS, 0.1)
    assert g.measurement_delay is None and g.n_joints == 2
    for name, value in c['matrices'].items():
        expected = np.asarray(value, dtype=np.float64)
        got = g.matrix(name)
        assert got.shape == expected.shape and got.dtype == np.float64
        assert np.array_equal(got, expected)             # bit-exact (repr floats)
    assert g.matrix('P_joint1')[1, 1] == 0.1 + 0.2
    assert g.matrix('scalar_like').shape == () and float(g.matrix('scalar_like')) == np.pi
    assert dict(g.scalars) == {'h': 0.1, 'sigma': 0.2, 'r_joint1': 0.861813, 'tiny': 1e-300,
                               'n': 3.0}
    assert g.scalar('r_joint1') == 0.861813
    assert g.design['J_m'] == [1.1407, 4.7142] and g.design['eps'] == 1e-7
    assert g.design['nested'] == {'a': [1, 2.5, None, True]}
    assert g.solver['name'] == 'CLARABEL' and g.solver['seconds'] == 0.04
    assert g.solver['per_joint']['joint1']['status'] == 'optimal'
    assert dict(g.certificate) == {'lmi9_joint1': -0.388, 'P_positive_joint1': -0.0878, 'ok': True}
    # read-only: frozen dataclass, proxy mappings, non-writeable arrays, matrix() copies
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.law = 'pd'  # type: ignore[misc]
    with pytest.raises(TypeError):
        g.matrices['k1'] = np.zeros(2)  # type: ignore[index]
    with pytest.raises(ValueError):
        g.matrices['k1'][0] = 0.0
    m = g.matrix('k1')
    m[0] = 99.0
    assert g.matrix('k1')[0] == 3.0


def test_file_layout_is_plain_yaml(gains_path: Path) -> None:
    doc = yaml.safe_load(gains_path.read_text())
    assert list(doc) == ['format_version', 'law', 'model', 'joint_names', 'delay',
                         'measurement_delay', 'design', 'matrices', 'scalars', 'solver',
                         'certificate']
    assert doc['format_version'] == 1
    assert doc['matrices']['P_joint1']['shape'] == [2, 2]
    assert doc['matrices']['P_joint1']['data'] == [0.843383, 0.2279970001, 0.2279970001,
                                                   0.1 + 0.2]   # row-major
    assert doc['matrices']['empty'] == {'shape': [0, 3], 'data': []}


def test_sha256_is_of_the_bytes_and_stable(tmp_path: Path, gains_path: Path) -> None:
    g1 = read_gains(gains_path)
    g2 = read_gains(gains_path)
    assert g1.sha256 == g2.sha256 == hashlib.sha256(gains_path.read_bytes()).hexdigest()
    # deterministic writer: the same content gives the same bytes, hence the same hash
    other = tmp_path / 'again.yaml'
    written = write_gains(other, **contents())
    assert written.sha256 == g1.sha256
    assert other.read_bytes() == gains_path.read_bytes()
    # any change of content changes it
    changed = write_gains(tmp_path / 'changed.yaml',
                          **contents(scalars={'h': 0.1, 'sigma': 0.2000000000000001}))
    assert changed.sha256 != g1.sha256


def test_write_refuses_to_overwrite(gains_path: Path) -> None:
    before = gains_path.read_bytes()
    with pytest.raises(GainsFileError, match='path: exists'):
        write_gains(gains_path, **contents(delay=0.2))
    assert gains_path.read_bytes() == before
    g = write_gains(gains_path, **contents(delay=0.2), overwrite=True)
    assert g.delay == 0.2 and read_gains(gains_path).delay == 0.2
    assert not [p for p in gains_path.parent.iterdir() if p.name.endswith('.tmp')]


def test_write_refuses_bad_fields(tmp_path: Path) -> None:
    cases: list[tuple[dict[str, Any], str]] = [
        ({'law': ''}, 'law'),
        ({'model': 3}, 'model'),
        ({'joint_names': ['joint1', 'joint1']}, 'joint_names'),
        ({'joint_names': []}, 'joint_names'),
        ({'delay': -0.1}, 'delay'),
        ({'delay': float('nan')}, 'delay'),
        ({'measurement_delay': float('inf')}, 'measurement_delay'),
        ({'matrices': {'K': [[1.0, float('nan')]]}}, r'matrices\.K\.data\[1\]'),
        ({'matrices': {'K': [[1.0], [1.0, 2.0]]}}, r'matrices\.K'),
        ({'scalars': {'h': float('inf')}}, r'scalars\.h'),
        ({'scalars': {'flag': True}}, r'scalars\.flag'),
        ({'design': {'x': object()}}, r'design\.x'),
        ({'solver': {'name': 'CLARABEL', 'status': 'optimal'}}, r'solver\.seconds'),
        ({'certificate': {'lmi9': -1.0}}, r'certificate\.ok'),
        ({'certificate': {'lmi9': 0.27, 'ok': True}}, r'certificate\.ok.*lmi9'),
        ({'certificate': {'ok': True}}, 'certificate'),
    ]
    for i, (change, field) in enumerate(cases):
        path = tmp_path / f'bad{i}.yaml'
        with pytest.raises(GainsFileError, match=field):
            write_gains(path, **contents(**change))
        assert not path.exists(), change
    with pytest.raises(GainsFileError, match='directory'):
        write_gains(tmp_path / 'missing_dir' / 'g.yaml', **contents())


def test_uncertified_file_is_written_but_not_read(tmp_path: Path) -> None:
    path = tmp_path / 'failed.yaml'
    g = write_gains(path, **contents(certificate={'lmi9_joint2': 0.27, 'ok': False}))
    assert g.certificate['ok'] is False
    with pytest.raises(GainsFileError, match=r'certificate\.ok: is false.*lmi9_joint2'):
        read_gains(path)


@pytest.mark.parametrize('kwargs, fragments', [
    ({'law': 'pd'}, ['law', "'delay_based'", "'pd'"]),
    ({'model': 'arm2dof'}, ['model', "'motor_joints'", "'arm2dof'"]),
    ({'joint_names': ('joint1', 'joint2', 'joint3')},
     ['joint_names', 'joint count', 'file has 2', 'expected 3']),
    ({'joint_names': ('joint1',)}, ['joint_names', 'joint count', 'file has 2', 'expected 1']),
    ({'joint_names': ('joint2', 'joint1')},
     ['joint_names', "['joint1', 'joint2']", "['joint2', 'joint1']"]),
    ({'delay': 0.2}, ['delay', '0.1 s', '0.2 s']),
    ({'delay': 0.1 + 1e-6}, ['delay', '0.1 s', '0.100001 s']),
    ({'measurement_delay': 0.05}, ['measurement_delay', 'none', '0.05 s']),
])
def test_read_refuses_scenario_mismatch(gains_path: Path, kwargs: dict[str, Any],
                                        fragments: list[str]) -> None:
    with pytest.raises(GainsFileError) as info:
        read_gains(gains_path, **kwargs)
    msg = str(info.value)
    assert str(gains_path) in msg
    for fragment in fragments:
        assert fragment in msg, (fragment, msg)


def test_read_delay_tolerance_and_measurement_delay(tmp_path: Path, gains_path: Path) -> None:
    assert read_gains(gains_path, delay=0.1 + 5e-10).delay == 0.1
    assert read_gains(gains_path, delay=0.1004, delay_tol=1e-3).delay == 0.1
    path = tmp_path / 'md.yaml'
    write_gains(path, **contents(measurement_delay=0.05))
    assert read_gains(path, measurement_delay=0.05).measurement_delay == 0.05
    with pytest.raises(GainsFileError,
                       match=r'measurement_delay: file has 0\.05 s, expected 0\.1 s'):
        read_gains(path, measurement_delay=0.1)


def _mutated(tmp_path: Path, source: Path, mutate: Callable[[dict[str, Any]], Any]) -> Path:
    doc = yaml.safe_load(source.read_text())
    result = mutate(doc)
    path = tmp_path / 'mutated.yaml'
    path.write_text(yaml.safe_dump(doc if result is None else result, sort_keys=False))
    return path


FIELDS = ('format_version', 'law', 'model', 'joint_names', 'delay', 'measurement_delay',
          'design', 'matrices', 'scalars', 'solver', 'certificate')


@pytest.mark.parametrize('field', FIELDS)
def test_read_refuses_missing_field(tmp_path: Path, gains_path: Path, field: str) -> None:
    path = _mutated(tmp_path, gains_path, lambda d: d.pop(field) and None)
    with pytest.raises(GainsFileError, match=f': {field}: missing'):
        read_gains(path)


def _set(*keys: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def mutate(doc: dict[str, Any]) -> None:
        node = doc
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return mutate


@pytest.mark.parametrize('mutate, pattern', [
    (_set('format_version', value=2), r'format_version: file has 2, this reader supports 1'),
    (_set('surprise', value=1), r'surprise: unknown field'),
    (_set('law', value=None), r'law: must be a non-empty string'),
    (_set('joint_names', value='joint1'), r'joint_names: must be a non-empty list'),
    (_set('delay', value='0.1'), r'delay: must be a number'),
    (_set('delay', value=float('inf')), r'delay: must be finite'),
    (_set('matrices', 'k1', 'data', value=[3.0]),
     r'matrices\.k1\.data: has 1 values, shape \[2\] needs 2'),
    (_set('matrices', 'k1', 'shape', value=[2, 2]),
     r'matrices\.k1\.data: has 2 values, shape \[2, 2\] needs 4'),
    (_set('matrices', 'k1', 'shape', value=[-2]), r'matrices\.k1\.shape'),
    (_set('matrices', 'k1', 'shape', value='2'), r'matrices\.k1\.shape'),
    (_set('matrices', 'k1', 'data', value=[3.0, float('nan')]),
     r'matrices\.k1\.data\[1\]: must be finite'),
    (_set('matrices', 'k1', 'data', value=[3.0, 'x']),
     r'matrices\.k1\.data\[1\]: must be a number'),
    (_set('matrices', 'k1', value={'data': [1.0, 2.0]}),
     r'matrices\.k1: must have exactly the keys'),
    (_set('matrices', value=[1, 2]), r'matrices: must be a mapping'),
    (_set('scalars', 'h', value=float('-inf')), r'scalars\.h: must be finite'),
    (_set('solver', 'seconds', value=-1.0), r'solver\.seconds: must be >= 0'),
    (_set('solver', 'status', value=''), r'solver\.status'),
    (_set('certificate', 'ok', value=False), r'certificate\.ok: is false'),
    (_set('certificate', 'ok', value='yes'), r'certificate\.ok: must be true or false'),
    (_set('certificate', 'lmi9_joint1', value=0.5),
     r'certificate\.ok: is true but.*lmi9_joint1'),
    (_set('certificate', 'lmi9_joint1', value=float('nan')),
     r'certificate\.lmi9_joint1: must be finite'),
])
def test_read_refuses_malformed(tmp_path: Path, gains_path: Path,
                                mutate: Callable[[dict[str, Any]], None], pattern: str) -> None:
    path = _mutated(tmp_path, gains_path, mutate)
    with pytest.raises(GainsFileError, match=pattern):
        read_gains(path)


def test_read_refuses_missing_and_non_yaml(tmp_path: Path) -> None:
    with pytest.raises(GainsFileError, match=r'path: gains file not found'):
        read_gains(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('law: [unclosed\n  : :\n')
    with pytest.raises(GainsFileError, match=r'file: not valid YAML'):
        read_gains(bad)
    bad.write_bytes(b'\xff\xfe\x00garbage')
    with pytest.raises(GainsFileError, match=r'file: not valid YAML'):
        read_gains(bad)
    bad.write_text('- 1\n- 2\n')
    with pytest.raises(GainsFileError, match=r'file: must be a mapping'):
        read_gains(bad)
    with pytest.raises(GainsFileError, match=r'path: cannot read'):
        read_gains(tmp_path)                       # a directory


def test_missing_matrix_and_scalar_are_named(gains_path: Path) -> None:
    g = read_gains(gains_path)
    with pytest.raises(GainsFileError, match=r"matrices\.K: not in the file; it has \['P_joint1'"):
        g.matrix('K')
    with pytest.raises(GainsFileError, match=r'scalars\.r_joint2: not in the file'):
        g.scalar('r_joint2')
    assert issubclass(GainsFileError, ValueError)


def test_a_gains_file_missing_a_gain_of_its_law_is_refused(tmp_path: Path) -> None:
    from delay_controller.registry import params_with_gains
    path = tmp_path / 'no_k1.yaml'
    write_gains(path, **contents(matrices={'k2': [2.0, 53.0]}))
    with pytest.raises(GainsFileError, match=r"matrices: missing \['k1'\]"):
        params_with_gains(str(path), 'delay_based', 'motor_joints', JOINTS, {})
    # set explicitly, it does not need to be in the file
    params, _ = params_with_gains(str(path), 'delay_based', 'motor_joints', JOINTS,
                                  {'k1': [3.0, 215.0]})
    assert params['k1'] == [3.0, 215.0] and params['k2'] == [2.0, 53.0]
