"""Package-level checks run by `colcon test`: metadata complete, entry points importable."""

from __future__ import annotations

import importlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path

PKG = 'delay_controller'
ROOT = Path(__file__).resolve().parents[1]


def test_package_xml_is_format_3_ament_python_with_real_dependencies() -> None:
    tree = ET.parse(ROOT / 'package.xml').getroot()
    assert tree.get('format') == '3'
    assert tree.findtext('name') == PKG
    assert tree.find('export/build_type').text == 'ament_python'
    depends = {e.text for e in tree.findall('exec_depend')}
    assert 'rclpy' in depends and 'python3-numpy' in depends
    assert tree.findtext('license') and tree.find('maintainer') is not None


def test_resource_marker_and_setup_cfg() -> None:
    assert (ROOT / 'resource' / PKG).is_file()
    cfg = (ROOT / 'setup.cfg').read_text()
    assert f'$base/lib/{PKG}' in cfg


def test_console_entry_points_import() -> None:
    text = (ROOT / 'setup.py').read_text()
    entries = re.findall(r"'(\w+) = ([\w.]+):(\w+)'", text)
    assert entries
    for _, module, function in entries:
        assert callable(getattr(importlib.import_module(module), function))
