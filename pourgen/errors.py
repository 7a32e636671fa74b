"""Errors a user can act on.

A :class:`UserError` is bad input: a wrong config key, a missing file, an impossible
parameter, a corrupt record, a full disk. The CLI prints its message as one line and
exits with code 2, without a traceback. A :class:`SimulationBlowUp` is a simulation that
became unstable: one line too, exit code 3 (rerunning the same inputs repeats it).
Everything else is a bug and keeps its traceback.
"""


class UserError(Exception):
    """Bad input, reported to the user as one line (exit code 2)."""

    exit_code = 2


class StageUnavailable(UserError):
    """A stage whose optional dependencies are not installed."""


class SimulationBlowUp(RuntimeError):
    """The simulation produced NaN, an impossible density, or runaway mass (exit code 3)."""

    exit_code = 3
