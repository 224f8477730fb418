"""Error types that the command line maps to exit codes: bad input exits 2, a failed check exits 1."""


class InputError(Exception):
    """Bad user input: a missing, unreadable or malformed file, or data that cannot be used.

    The message is one line that names the file (when there is one) and the cause.
    """

    def __init__(self, cause: str, path=None):
        self.path = None if path is None else str(path)
        self.cause = cause
        super().__init__(f"{self.path}: {cause}" if self.path else cause)


class CheckFailed(Exception):
    """A verification ran on good input and its verdict is 'fail'."""
