"""Domain ids: a hand-set ROS_DOMAIN_ID is registered, so an automatic run never picks it."""

from __future__ import annotations

import subprocess
import sys
import tempfile

import pytest

from delay_tools.launch import domains


def test_a_hand_set_domain_is_skipped_by_automatic_reservations(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))
    monkeypatch.setenv('ROS_DOMAIN_ID', '200')
    assert domains.ensure_domain_id() == '200'
    # another process of the project asks for a free id in [200, 201]: 200 is taken
    code = ('import tempfile; tempfile.tempdir = %r\n'
            'from delay_tools.launch.domains import reserve_domain_ids\n'
            'print(reserve_domain_ids(1, first=200, last=201))' % str(tmp_path))
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.strip() == '201'


@pytest.mark.parametrize('value', ['abc', '-1', '233', '1e3', ''])
def test_a_bad_hand_set_domain_is_refused(monkeypatch, value) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', value)
    with pytest.raises(ValueError, match='ROS_DOMAIN_ID'):
        domains.ensure_domain_id()
