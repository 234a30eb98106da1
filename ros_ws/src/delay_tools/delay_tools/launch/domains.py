"""ROS domain ids for runs: one free domain (or block) per run, held by an flock for its life."""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

_DOMAIN_LOCKS: list[int] = []  # file descriptors held for the life of the process
_HELD: set[int] = set()  # the domain ids those descriptors lock
#: The ROS 2 domain ids (rmw_fastrtps on Linux: 0-232).
DOMAIN_RANGE = (0, 232)


def _lock_dir() -> Path:
    lock_dir = Path(tempfile.gettempdir()) / 'delay_loop_domains'
    lock_dir.mkdir(parents=True, exist_ok=True)
    return lock_dir


def reserve_domain_ids(count: int = 1, *, first: int = 20, last: int = 232) -> int:
    """Reserve ``count`` consecutive ROS domain ids no other process of this project on this
    machine holds, and return the first.

    Each id is an flock'ed file under ``$TMPDIR/delay_loop_domains``; the locks live as long as
    this process (children inherit ``ROS_DOMAIN_ID``, not the locks: the reserving process must
    outlive them, as the launcher and the test session do).

    Args:
        count: number of consecutive ids (blocks are aligned to ``count``).
        first, last: the inclusive range of ids to choose from.

    Raises:
        RuntimeError: every id in [first, last] is taken.
    """
    lock_dir = _lock_dir()
    for base in range(first, last - count + 2):
        if count > 1 and base % count:
            continue  # blocks are aligned, so two blocks never overlap partially
        held: list[int] = []
        for domain in range(base, base + count):
            fd = os.open(lock_dir / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                break
            held.append(fd)
        if len(held) == count:
            _DOMAIN_LOCKS.extend(held)
            _HELD.update(range(base, base + count))
            return base
        for fd in held:
            os.close(fd)
    raise RuntimeError(f'no free block of {count} ROS domain ids in [{first}, {last}]')


def register_domain_id(domain: int) -> bool:
    """Register a hand-set ``domain`` in the locks, so automatic reservations skip it.

    A shared flock on its lock file, held while this process lives (several hand-set runs may
    share an id on purpose; an automatic one never takes it).

    Returns:
        True if registered (or already held here); False if a reservation of another process
        of this project holds it (it is skipped by automatic runs already).
    """
    if domain in _HELD:
        return True
    fd = os.open(_lock_dir() / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False
    _DOMAIN_LOCKS.append(fd)
    _HELD.add(domain)
    return True


def ensure_domain_id() -> str:
    """``ROS_DOMAIN_ID`` of this process: the user's, or else one reserved here (and set).

    The reservation is held while this process lives, so concurrent runs never share a domain.
    A hand-set id is checked (an integer in :data:`DOMAIN_RANGE`) and registered
    (:func:`register_domain_id`), so an automatic run started meanwhile does not pick it.

    Raises:
        ValueError: a hand-set ``ROS_DOMAIN_ID`` that is not an integer in 0..232.
    """
    if 'ROS_DOMAIN_ID' not in os.environ:
        os.environ['ROS_DOMAIN_ID'] = str(reserve_domain_ids(1))
        return os.environ['ROS_DOMAIN_ID']
    text = os.environ['ROS_DOMAIN_ID']
    try:
        domain = int(text)
    except ValueError:
        raise ValueError(f'ROS_DOMAIN_ID={text!r} is not an integer') from None
    low, high = DOMAIN_RANGE
    if not low <= domain <= high:
        raise ValueError(f'ROS_DOMAIN_ID={domain} is outside {low}..{high}')
    register_domain_id(domain)
    return text
