"""The one exception type for mistakes a user can make (bad input, missing files, a run that
exists). The CLI prints its message as a single line and exits with status 2."""


class UsageError(Exception):
    """A user-facing error: its message names the bad value and what is expected."""
