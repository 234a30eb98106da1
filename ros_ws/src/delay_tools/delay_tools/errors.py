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


class LmiArgumentError(LmiError, ValueError):
    """An LMI argument has a bad value or shape (the message names the parameter)."""


class JensenLmiError(DelayToolsError, ValueError):
    """Bad arguments to the Jensen LMI tools (the message names the parameter)."""


class DdeError(DelayToolsError, ValueError):
    """A DDE argument has a bad value or shape (the message names the parameter)."""


class DesignError(DelayToolsError, ValueError):
    """A gain-design or linearisation argument has a bad value or shape (the message names it)."""


class ArgumentProblem(DelayToolsError, ValueError):
    """A command-line value is out of range (the message names the option; exit code 2)."""


#: The errors a command line reports as the user's bad argument (exit 2); anything else that
#: escapes a computation is a failure or a bug and is not disguised as one.
ARGUMENT_ERRORS: tuple[type[Exception], ...] = (
    ArgumentProblem, LmiArgumentError, JensenLmiError, DdeError, DesignError, ScenarioError)


class LiveViewError(DelayToolsError):
    """The live view (Foxglove WebSocket server) cannot start or serve (the message says why)."""


class SweepError(DelayToolsError, ValueError):
    """A sweep's grid, options or output directory is unusable."""
