"""The guidance package's own exceptions.

Every bad input a user can give raises one of these, with a message that names the
argument and what was expected. Backend (numpy, scipy, solver) errors are re-raised as
these types so callers need to catch one family only.
"""


class GuidanceError(Exception):
    """Base class of every error raised by ``guidance``."""


class InvalidInputError(GuidanceError, ValueError):
    """An argument has the wrong shape, a non-finite value or violates a stated condition."""


class SolverError(GuidanceError, RuntimeError):
    """A numerical step failed (a factorisation that should be positive definite was not)."""
