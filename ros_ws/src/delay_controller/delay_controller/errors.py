"""Exceptions raised by the delay_controller package."""

from __future__ import annotations


class ControllerError(Exception):
    """Base class of every error raised by delay_controller."""


class LawError(ControllerError, ValueError):
    """A control-law parameter or input has a bad value or shape (the message names it)."""


class GainsError(ControllerError, ValueError):
    """A gains file or gain matrix does not fit the controller's scenario."""


class GainsFileError(GainsError):
    """A gains file is missing, malformed, or does not fit the scenario (names the field)."""
