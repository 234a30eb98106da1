"""The run manifest: what a bag needs to say about how it was made."""

from __future__ import annotations

import platform
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

PACKAGES = ('delay_plant', 'delay_controller', 'delay_tools', 'ros-jazzy-rclpy', 'numpy',
            'scipy', 'mcap', 'rosbags')


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that shape a run ('missing' if not installed)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = 'missing'
    return out


def git_revision(path: Path | None = None) -> str:
    """The commit of the source tree, read from ``.git`` (no subprocess: nodes must not fork
    after ``rclpy.init``), or 'unknown'."""
    here = (path or Path(__file__)).resolve()
    for folder in (here, *here.parents):
        git = folder / '.git'
        if not git.is_dir():
            continue
        try:
            head = (git / 'HEAD').read_text().strip()
            if head.startswith('ref: '):
                ref = head[5:]
                ref_file = git / ref
                if ref_file.is_file():
                    return ref_file.read_text().strip()[:12]
                packed = git / 'packed-refs'
                if packed.is_file():
                    for line in packed.read_text().splitlines():
                        if line.endswith(' ' + ref):
                            return line.split()[0][:12]
                return 'unknown'
            return head[:12]
        except OSError:
            return 'unknown'
    return 'unknown'


def base_manifest() -> dict[str, Any]:
    """Versions, revision, host and creation time of a run."""
    return {
        'package_versions': package_versions(),
        'git_revision': git_revision(),
        'host': platform.node(),
        'python': platform.python_version(),
        'created_unix_ns': str(time.time_ns()),
    }
