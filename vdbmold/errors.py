"""Exceptions that vdbmold raises on purpose.

`InputError` means the user gave something unusable (a file that is not a mesh, a negative
thickness): the message names the constraint and what to do. `StageError` means the input was
valid but a stage found no solution (no silicone voxels at this voxel size, say). The CLI turns
both into one line on stderr and a non-zero exit code; anything else is a bug.
"""


class VdbmoldError(Exception):
    """Base class of the errors the CLI reports without a traceback."""

    exit_code = 1


class InputError(VdbmoldError, ValueError):
    """The input (file or parameter) violates a stated constraint."""

    exit_code = 2


class StageError(VdbmoldError, RuntimeError):
    """A stage ran on valid input but could not produce its result."""

    exit_code = 3


class EnvironmentProblem(VdbmoldError, ImportError):
    """A dependency is missing or broken; the message says how to fix it."""

    exit_code = 4


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (its type's name when it has none): what the CLI and a
    batch's table print."""
    return " ".join(str(exc).split()) or type(exc).__name__
