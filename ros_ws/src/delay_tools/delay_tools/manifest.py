"""The run manifest: what a bag needs to say about how it was made."""

from __future__ import annotations

import platform
import subprocess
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
    """``git describe --always --dirty`` of the source tree, or 'unknown'."""
    here = path or Path(__file__).resolve().parent
    try:
        result = subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=here,
                                capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return result.stdout.strip() or 'unknown'


def base_manifest() -> dict[str, Any]:
    """Versions, revision, host and creation time of a run."""
    return {
        'package_versions': package_versions(),
        'git_revision': git_revision(),
        'host': platform.node(),
        'python': platform.python_version(),
        'created_unix_ns': str(time.time_ns()),
    }
