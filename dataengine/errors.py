"""Exceptions with the exit status the CLI maps them to (see docs/format.md, "Commands")."""


class DataEngineError(Exception):
    """Base class. `exit_code` follows the contract: 1 a check found problems, 2 bad input/usage."""

    exit_code = 1


class InputError(DataEngineError):
    """Bad input: a bad recipe, an unreadable file, a malformed field. Exit status 2."""

    exit_code = 2


class RecipeError(InputError):
    """A recipe failed validation. The message names the file, the key path and what was expected."""


class FormatError(DataEngineError):
    """A stored sample or shard does not follow the sample format. Exit status 2 where a command
    reads it as input (loader, info, export, inspect); `verify` reports it as a problem (exit 1)."""

    exit_code = 2


class ShardError(FormatError):
    """A shard could not be read (corrupt, truncated, unsafe). The message names the shard."""


class BuildError(DataEngineError):
    """A build could not finish (a unit failed under the `stop` error policy)."""
