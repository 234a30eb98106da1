"""What a realtime run asks of the operating system: a SCHED_FIFO pacing thread and no idle states.

Two requests, each optional and each reported (granted or the reason it was not):

* :func:`request_fifo_priority`: the calling thread (the plant's pacing thread) gets the
  ``SCHED_FIFO`` policy at a priority 1..99, so a waking period step runs before every
  normally scheduled thread (the other nodes, the middleware's threads). Linux needs
  ``CAP_SYS_NICE`` (or an ``RLIMIT_RTPRIO``) for it.
* :class:`CpuLatencyRequest`: a PM QoS request on ``/dev/cpu_dma_latency``: while the file stays
  open the kernel keeps every CPU's wake-up latency at most the requested microseconds (0: the
  CPUs poll instead of halting). The request ends when the file is closed (at the latest when
  the process exits); nothing persists. Needs write access to the device (root by default).

Why both (README "Benchmark", realtime): on this 2-core virtual machine a bare 1 kHz
``clock_nanosleep`` loop in C had 94.6 % of its periods within half a period of 1 ms; the
halted vCPU wakes late. With the latency request 99.7 %, and a busy-waiting loop 100 %.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

#: The PM QoS device of the CPU wake-up latency (Linux).
CPU_DMA_LATENCY_DEVICE = '/dev/cpu_dma_latency'
#: SCHED_FIFO priorities Linux accepts.
FIFO_PRIORITY_RANGE = (1, 99)


@dataclass(frozen=True)
class Grant:
    """The outcome of one request.

    Attributes:
        requested: what was asked ('' = nothing was asked).
        granted: whether the operating system granted it.
        detail: why not, or what was granted (for the log and the diagnostics).
    """

    requested: str
    granted: bool
    detail: str


def grant_text(grant: Grant) -> str:
    """The outcome as reported (log, /diagnostics, bench): what was granted,
    ``not granted: <why>``, or ``not requested``."""
    if grant.granted:
        return grant.detail
    return f'not granted: {grant.detail}' if grant.requested else 'not requested'


def request_fifo_priority(priority: int) -> Grant:
    """Put the calling thread under SCHED_FIFO at ``priority``; 0 asks nothing.

    Raises:
        ValueError: ``priority`` outside 0 and 1..99.
    """
    if priority == 0:
        return Grant('', False, 'normal scheduling (realtime_priority 0)')
    low, high = FIFO_PRIORITY_RANGE
    if not low <= priority <= high:
        raise ValueError(f'parameter realtime_priority must be 0 or {low}..{high}, got {priority}')
    requested = f'SCHED_FIFO {priority}'
    if not hasattr(os, 'sched_setscheduler'):
        return Grant(requested, False, 'this platform has no sched_setscheduler')
    try:
        # pid 0 = the calling thread (Linux applies the policy per thread).
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return Grant(requested, False, 'not permitted (needs CAP_SYS_NICE or RLIMIT_RTPRIO)')
    except OSError as exc:
        return Grant(requested, False, f'refused: {exc}')
    return Grant(requested, True, requested)


def request_realtime(priority: int, latency: 'CpuLatencyRequest') -> dict[str, Grant]:
    """Both requests for the calling thread, in order: SCHED_FIFO at ``priority``, then
    ``latency.hold()``. Call it once the executor exists, so its threads are not FIFO.

    Returns:
        ``{'realtime_priority': ..., 'cpu_dma_latency': ...}`` (the parameters' names).
    """
    return {'realtime_priority': request_fifo_priority(priority),
            'cpu_dma_latency': latency.hold()}


class CpuLatencyRequest:
    """A PM QoS CPU wake-up latency request, held from :meth:`hold` to :meth:`release`.

    ``latency_us < 0`` asks nothing. A refused request (no device, no permission) is reported
    in :attr:`grant`, never raised: a realtime run goes on without it.
    """

    def __init__(self, latency_us: int, *, device: str = CPU_DMA_LATENCY_DEVICE) -> None:
        self.latency_us = int(latency_us)
        self.device = device
        self._fd: int | None = None
        self.grant = Grant('', False, 'no CPU latency request (cpu_dma_latency < 0)')

    def hold(self) -> Grant:
        """Open the device and write the request; the result is also :attr:`grant`."""
        if self.latency_us < 0 or self._fd is not None:
            return self.grant
        requested = f'cpu_dma_latency {self.latency_us} us'
        try:
            fd = os.open(self.device, os.O_WRONLY)
        except OSError as exc:
            self.grant = Grant(requested, False, f'{self.device}: {exc.strerror or exc}')
            return self.grant
        try:
            os.write(fd, struct.pack('i', self.latency_us))
        except OSError as exc:
            os.close(fd)
            self.grant = Grant(requested, False, f'{self.device}: {exc.strerror or exc}')
            return self.grant
        self._fd = fd
        self.grant = Grant(requested, True, requested)
        return self.grant

    @property
    def held(self) -> bool:
        """Whether the request is in force."""
        return self._fd is not None

    def release(self) -> None:
        """End the request (closing the device withdraws it); safe to call twice."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)
