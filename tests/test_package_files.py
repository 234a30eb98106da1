"""Package-level checks of the three ament_python packages: metadata complete, entry points import.

One test over the three packages (they used to be three identical copies in each package's
``test/``, which now holds that package's own behaviour tests, run by ``colcon test``).
"""

from __future__ import annotations

import importlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'ros_ws' / 'src'
PACKAGES = ('delay_plant', 'delay_controller', 'delay_tools')


@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_xml_is_format_3_ament_python_with_real_dependencies(pkg: str) -> None:
    tree = ET.parse(SRC / pkg / 'package.xml').getroot()
    assert tree.get('format') == '3'
    assert tree.findtext('name') == pkg
    assert tree.find('export/build_type').text == 'ament_python'
    depends = {e.text for e in tree.findall('exec_depend')}
    assert 'rclpy' in depends and 'python3-numpy' in depends
    assert tree.findtext('license') and tree.find('maintainer') is not None


@pytest.mark.parametrize('pkg', PACKAGES)
def test_resource_marker_and_setup_cfg(pkg: str) -> None:
    assert (SRC / pkg / 'resource' / pkg).is_file()
    cfg = (SRC / pkg / 'setup.cfg').read_text()
    assert f'$base/lib/{pkg}' in cfg


@pytest.mark.parametrize('pkg', PACKAGES)
def test_console_entry_points_import(pkg: str) -> None:
    text = (SRC / pkg / 'setup.py').read_text()
    entries = re.findall(r"'(\w+) = ([\w.]+):(\w+)'", text)
    assert entries
    for _, module, function in entries:
        assert callable(getattr(importlib.import_module(module), function))
