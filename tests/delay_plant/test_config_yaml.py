"""Resource exhaustion (issue 12, class 5): every configuration file is bounded and alias-free.

Table-driven over the three readers (scenario, gains file, bag metadata.yaml): a "billion laughs"
block, a 100 MB file, a directory, binary bytes, each refused with one error of the reader's own
class in well under a second.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from delay_controller.errors import GainsFileError
from delay_controller.gains import read_gains
from delay_plant.config_yaml import MAX_CONFIG_BYTES, load_yaml_file, load_yaml_text
from delay_tools.bags.reader import bag_layout
from delay_tools.errors import BagError, ScenarioError
from delay_tools.loop.scenario import Scenario

LAUGHS = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + ''.join(
    f'{chr(98 + k)}: &{chr(98 + k)} [{",".join(["*" + chr(97 + k)] * 9)}]\n' for k in range(8))


def _scenario(tmp: Path) -> tuple[Path, object]:
    path = tmp / 'scenario.yaml'
    return path, lambda: Scenario.from_yaml(path)


def _gains(tmp: Path) -> tuple[Path, object]:
    path = tmp / 'gains.yaml'
    return path, lambda: read_gains(path)


def _metadata(tmp: Path) -> tuple[Path, object]:
    (tmp / 'bag').mkdir()
    return tmp / 'bag' / 'metadata.yaml', lambda: bag_layout(tmp / 'bag')


READERS = [('scenario', _scenario, ScenarioError), ('gains file', _gains, GainsFileError),
           ('metadata.yaml', _metadata, BagError)]


def _big(path: Path) -> None:
    with path.open('wb') as f:  # sparse: 100 MB without writing them
        f.truncate(100 * 1024 * 1024)


BAD_FILES = [
    ('billion laughs', lambda p: p.write_text(LAUGHS), 'aliases'),
    ('alias in a mapping', lambda p: p.write_text('x: &x {duration: 1.0}\ny: *x\n'), 'aliases'),
    ('100 MB file', _big, f'larger than {MAX_CONFIG_BYTES} bytes'),
    ('binary bytes', lambda p: p.write_bytes(b'\xff\xfe\x00garbage\x89PNG'), 'not UTF-8'),
    ('a directory', lambda p: p.mkdir(), 'is a directory'),
    ('missing', lambda p: None, None),
]


@pytest.mark.parametrize('reader', READERS, ids=[r[0] for r in READERS])
@pytest.mark.parametrize('case', BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_configuration_files_are_refused_fast(reader, case, tmp_path) -> None:
    _, target, error = reader
    what, make, text = case
    path, read = target(tmp_path)
    make(path)
    start = time.perf_counter()
    with pytest.raises(error) as err:
        read()
    assert time.perf_counter() - start < 0.5
    if what == 'a directory' and error is BagError:
        text = 'holds no metadata.yaml'  # a bag whose metadata.yaml is a directory
    if text is not None:
        assert text in str(err.value)


def test_anchors_without_aliases_and_plain_files_still_load(tmp_path) -> None:
    assert load_yaml_text('a: &x 1\nb: "&not an anchor"\n', error=ValueError) == \
        {'a': 1, 'b': '&not an anchor'}
    path = tmp_path / 's.yaml'
    path.write_text('duration: 2.0\n')
    assert load_yaml_file(path, error=ValueError) == {'duration': 2.0}
    assert Scenario.from_yaml(path).duration == 2.0
