"""Exceptions raised by the delay_tools package (callers catch these, not ``Exception``)."""

from __future__ import annotations


class DelayToolsError(Exception):
    """Base class of every error raised by delay_tools."""


class ScenarioError(DelayToolsError, ValueError):
    """A scenario file or parameter has a bad value (the message names the field)."""


class RelayError(DelayToolsError, ValueError):
    """A relay parameter or an input message cannot be handled."""


class BagError(DelayToolsError):
    """A bag cannot be written or read (missing, truncated, corrupt or inconsistent)."""


# Gains files are read by the controller node, so their error lives in delay_controller.
from delay_controller.errors import GainsFileError  # noqa: E402,F401  (re-exported)


class LmiError(DelayToolsError):
    """An LMI problem cannot be built or solved (bad dimensions, solver failure)."""
