"""Exceptions raised by the delay_plant package."""

from __future__ import annotations


class PlantError(Exception):
    """Base class of every error raised by delay_plant."""


class ModelError(PlantError, ValueError):
    """A model parameter or state has a bad value or shape (the message names it)."""


class CommandError(PlantError, ValueError):
    """A joint command cannot be applied (names, lengths or values do not fit)."""


class JointStateError(PlantError, ValueError):
    """A JointState's joint names do not fit the model (duplicates, missing or foreign names)."""


class LockstepError(PlantError):
    """The lockstep protocol is broken: a command for another tick, or none before the deadline."""
