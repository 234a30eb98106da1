"""Issue 12, class 1: ``--overwrite`` never removes anything but a bag this project wrote.

Table-driven over the three ways to overwrite (the writer, ``recover``, ``run``) and over what
may sit at the output: every case plants sentinel files beside and (where it is a directory)
inside the output, then checks that a refused overwrite changed no byte of them, and that an
allowed one replaced exactly the old bag.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest

from delay_tools.bags.cdr import clock_cdr
from delay_tools.bags.reader import topic_counts
from delay_tools.bags.recover import recover
from delay_tools.bags.writer import MANIFEST_NAME, BagWriter, check_replaceable, is_project_bag
from delay_tools.errors import BagError

CLOCK = 'rosgraph_msgs/msg/Clock'


def make_bag(path: Path, ticks: int = 5) -> Path:
    """A small bag written by this project (with a manifest record)."""
    with BagWriter(path) as bag:
        bag.add_topic('/clock', CLOCK)
        bag.add_metadata(MANIFEST_NAME, {'seed': '1'})
        for k in range(ticks):
            bag.write('/clock', clock_cdr(k), k)
    return path


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> bytes)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob('*'))
            if p.is_file()}


# --------------------------------------------------------------------------- what is there

def _not_a_bag(out: Path) -> None:
    out.mkdir()
    (out / 'notes.txt').write_text('my thesis')


def _bag_with_a_note_inside(out: Path) -> None:
    make_bag(out)
    (out / 'notes.txt').write_text('keep me')


def _bag_with_a_subfolder(out: Path) -> None:
    make_bag(out)
    (out / 'other').mkdir()
    (out / 'other' / 'x.txt').write_text('keep me')


def _foreign_bag(out: Path) -> None:
    """A rosbag2 layout whose MCAP file another tool wrote (header library not ours)."""
    from mcap.writer import Writer
    out.mkdir()
    with (out / 'b_0.mcap').open('wb') as stream:
        w = Writer(stream)
        w.start(profile='ros2', library='rosbag2')
        w.finish()
    (out / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  relative_file_paths: [b_0.mcap]\n')


def _killed_recording(out: Path) -> None:
    """A recording cut short (no metadata.yaml): only recover may read it, never replace it."""
    make_bag(out)
    (out / 'metadata.yaml').unlink()


def _binary_metadata(out: Path) -> None:
    out.mkdir()
    (out / 'metadata.yaml').write_bytes(b'\xff\xfe\x00garbage')


def _parent_of_bags(out: Path) -> None:
    out.mkdir()
    make_bag(out / 'run1')
    (out / 'README').write_text('runs of the week')


def _a_file(out: Path) -> None:
    out.write_text('not a directory')


def _symlink_to_a_bag(out: Path) -> None:
    target = make_bag(out.with_name('real_bag'))
    out.symlink_to(target)


REFUSED: dict[str, Callable[[Path], None]] = {
    'a folder that is not a bag': _not_a_bag,
    'a bag with a note inside': _bag_with_a_note_inside,
    'a bag with a subfolder': _bag_with_a_subfolder,
    'a rosbag2 bag another tool wrote': _foreign_bag,
    'a recording cut short (no metadata.yaml)': _killed_recording,
    'a binary metadata.yaml': _binary_metadata,
    'a folder of bags': _parent_of_bags,
    'a file': _a_file,
    'a symlink to a bag': _symlink_to_a_bag,
}


def _write_with_writer(out: Path, tmp: Path) -> None:
    with BagWriter(out, overwrite=True) as bag:
        bag.add_topic('/clock', CLOCK)


def _write_with_recover(out: Path, tmp: Path) -> None:
    recover(make_bag(tmp / 'source'), out, overwrite=True)


def _write_with_run(out: Path, tmp: Path) -> None:
    """``python -m delay_tools run --out OUT --overwrite``: refused before any node starts."""
    result = subprocess.run([sys.executable, '-m', 'delay_tools', 'run', '--duration', '0.01',
                             '--out', str(out), '--overwrite', '--no-analysis'],
                            capture_output=True, text=True, timeout=120, check=False)
    if result.returncode == 2 and 'run:' in result.stderr:
        raise BagError(result.stderr)
    raise AssertionError(f'run exited {result.returncode}: {result.stderr[-2000:]}')


WRITERS: dict[str, Callable[[Path, Path], None]] = {
    'BagWriter(overwrite=True)': _write_with_writer,
    'recover --overwrite': _write_with_recover,
}


@pytest.mark.parametrize('writer', list(WRITERS))
@pytest.mark.parametrize('case', list(REFUSED))
def test_overwrite_refuses_anything_but_a_bag_of_ours(tmp_path: Path, case: str,
                                                      writer: str) -> None:
    area = tmp_path / 'area'
    area.mkdir()
    (area / 'beside.txt').write_text('a sentinel beside the output')
    out = area / 'out'
    REFUSED[case](out)
    before = snapshot(area)
    with pytest.raises(BagError, match='not a bag this project wrote|not a directory|contains'):
        WRITERS[writer](out, tmp_path)
    assert snapshot(area) == before
    assert not list(area.glob('out.partial-*'))


@pytest.mark.parametrize('case', ['a folder that is not a bag', 'a bag with a note inside',
                                  'a folder of bags'])
def test_run_overwrite_refuses_before_starting(tmp_path: Path, case: str) -> None:
    area = tmp_path / 'area'
    area.mkdir()
    (area / 'beside.txt').write_text('sentinel')
    out = area / 'out'
    REFUSED[case](out)
    before = snapshot(area)
    with pytest.raises(BagError, match='not a bag this project wrote'):
        _write_with_run(out, tmp_path)
    assert snapshot(area) == before


@pytest.mark.parametrize('writer', list(WRITERS))
def test_overwrite_replaces_a_bag_of_ours_and_only_it(tmp_path: Path, writer: str) -> None:
    area = tmp_path / 'area'
    area.mkdir()
    (area / 'beside.txt').write_text('sentinel')
    out = make_bag(area / 'out', ticks=9)
    assert is_project_bag(out)
    WRITERS[writer](out, tmp_path)
    assert (area / 'beside.txt').read_text() == 'sentinel'
    assert sorted(p.name for p in area.iterdir()) == ['beside.txt', 'out']
    assert sorted(p.name for p in out.iterdir()) == ['metadata.yaml', 'out_0.mcap']
    assert topic_counts(out) != {'/clock': 9}  # the new bag, not the old one
    assert is_project_bag(out)


def test_empty_directory_and_absent_path_are_fine(tmp_path: Path) -> None:
    (tmp_path / 'empty').mkdir()
    check_replaceable(tmp_path / 'empty')
    check_replaceable(tmp_path / 'absent')
    make_bag(tmp_path / 'empty')
    assert topic_counts(tmp_path / 'empty') == {'/clock': 5}


def test_a_failed_replacement_leaves_the_old_bag_intact(tmp_path: Path) -> None:
    old = make_bag(tmp_path / 'run', ticks=7)
    before = snapshot(old)

    class Boom(RuntimeError):
        pass

    with pytest.raises(Boom), BagWriter(old, overwrite=True) as bag:
        bag.add_topic('/clock', CLOCK)
        bag.write('/clock', clock_cdr(1), 1)
        assert snapshot(old) == before  # nothing touched while the new bag is written
        raise Boom
    assert snapshot(old) == before
    staged = list(tmp_path.glob('run.partial-*'))
    assert len(staged) == 1 and topic_counts(staged[0]) == {'/clock': 1}  # complete, beside

    # A close without commit (the recorder's failed run) keeps the old bag too.
    bag2 = BagWriter(make_bag(tmp_path / 'run2'), overwrite=True)
    bag2.close(commit=False)
    assert topic_counts(tmp_path / 'run2') == {'/clock': 5}
    assert bag2.location != bag2.path and (bag2.location / 'metadata.yaml').is_file()


@pytest.mark.parametrize('where', ['the source itself', 'the parent of the source',
                                   'the grandparent of the source', 'the source mcap file'])
@pytest.mark.parametrize('overwrite', [True, False])
def test_recover_never_writes_over_its_source(tmp_path: Path, where: str,
                                              overwrite: bool) -> None:
    root = tmp_path / 'runs'
    source = make_bag(root / 'week' / 'bag')
    (root / 'week' / 'notes.txt').write_text('sentinel')
    out = {'the source itself': source, 'the parent of the source': source.parent,
           'the grandparent of the source': root,
           'the source mcap file': source / 'bag_0.mcap'}[where]
    before = snapshot(tmp_path)
    with pytest.raises(BagError):
        recover(source, out, overwrite=overwrite)
    assert snapshot(tmp_path) == before


def test_recover_cli_into_parent_is_refused_with_exit_1(tmp_path: Path) -> None:
    source = make_bag(tmp_path / 'bag')
    (tmp_path / 'notes.txt').write_text('sentinel')
    result = subprocess.run([sys.executable, '-m', 'delay_tools', 'recover', str(source),
                             '--out', str(tmp_path), '--overwrite'], capture_output=True,
                            text=True, timeout=60, check=False)
    assert result.returncode == 1
    assert 'contains it' in result.stderr and 'Traceback' not in result.stderr
    assert (tmp_path / 'notes.txt').read_text() == 'sentinel'
    assert topic_counts(source) == {'/clock': 5}
