"""One bounded, alias-free YAML reader for every configuration file the project reads.

Scenario files, gains files and a bag's ``metadata.yaml`` all go through :func:`load_yaml_file`:
the file must be a regular file of at most ``max_bytes`` (default :data:`MAX_CONFIG_BYTES`),
UTF-8 text, and YAML without aliases (``*name``): an alias lets a few hundred bytes stand for
gigabytes ("billion laughs"), and no file this project writes uses one. Every refusal is one
exception of the caller's class, naming the file, raised in well under a second.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

__all__ = ['MAX_CONFIG_BYTES', 'load_yaml_file', 'load_yaml_text', 'read_config_bytes']

#: Largest configuration file read, bytes (1 MiB; the project's own files are a few kB).
MAX_CONFIG_BYTES = 1 << 20

_FAST_LOADER: Any = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class _NoAliasLoader(yaml.SafeLoader):
    """SafeLoader that refuses aliases instead of expanding them."""

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102 (PyYAML hook)
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f'YAML aliases (*{event.anchor}) are not accepted in a '
                'configuration file', event.start_mark)
        return super().compose_node(parent, index)


def read_config_bytes(path: str | os.PathLike[str], *, error: type[Exception],
                      what: str = 'file', max_bytes: int = MAX_CONFIG_BYTES) -> bytes:
    """The bytes of a configuration file, refused if it is not a regular file or too large.

    Raises:
        error: missing, not a regular file (a directory), unreadable or larger than
            ``max_bytes`` bytes.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise error(f'{what} {p} is a directory, not a file')
        if not p.exists():
            raise error(f'{what} {p} does not exist')
        if not p.is_file():
            raise error(f'{what} {p} is not a regular file')
        with p.open('rb') as stream:
            raw = stream.read(max_bytes + 1)
    except OSError as exc:
        raise error(f'{what} {p} cannot be read: {exc.strerror or exc}') from None
    if len(raw) > max_bytes:
        raise error(f'{what} {p} is larger than {max_bytes} bytes: refused (a configuration '
                    'file is a few kB)')
    return raw


def load_yaml_text(raw: bytes | str, *, error: type[Exception], where: str = 'file') -> Any:
    """Parse UTF-8 YAML ``raw`` without aliases (SafeLoader tags only).

    Raises:
        error: not UTF-8, not valid YAML, or uses an alias.
    """
    try:
        text = raw.decode('utf-8') if isinstance(raw, bytes) else raw
    except UnicodeDecodeError as exc:
        raise error(f'{where}: not valid YAML (not UTF-8 text: {exc.reason} at byte '
                    f'{exc.start})') from None
    # An alias needs an anchor (&name): without one the fast C loader is safe.
    loader = _NoAliasLoader if '&' in text else _FAST_LOADER
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 (safe loaders only)
    except yaml.YAMLError as exc:
        raise error(f'{where}: not valid YAML ({exc})') from None
    except RecursionError:  # the pure-Python loader on very deep nesting
        raise error(f'{where}: not valid YAML (nested too deeply)') from None


def load_yaml_file(path: str | os.PathLike[str], *, error: type[Exception],
                   what: str = 'file', max_bytes: int = MAX_CONFIG_BYTES) -> Any:
    """:func:`read_config_bytes` then :func:`load_yaml_text` (the document, None if empty).

    Raises:
        error: see both functions; the message names ``what`` and the path.
    """
    raw = read_config_bytes(path, error=error, what=what, max_bytes=max_bytes)
    return load_yaml_text(raw, error=error, where=f'{what} {Path(path)}')
