"""Error types that the command line maps to exit codes: bad input exits 2, a failed check exits 1."""

import os


def printable(text) -> str:
    """text (a str, bytes or a path) with every byte that is not UTF-8 written as \\xNN, safe to print and write.

    A POSIX file name is bytes; Python gives the bytes that are not UTF-8 as lone surrogates, which a UTF-8
    terminal, a YAML file or a report's font cannot take. Other lone surrogates (a YAML "\\ud800" escape) are
    written as \\uNNNN.
    """
    text = os.fsdecode(text)
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


class InputError(Exception):
    """Bad user input: a missing, unreadable or malformed file, or data that cannot be used.

    The message is one line that names the file (when there is one) and the cause, printable (see printable).
    """

    def __init__(self, cause: str, path=None):
        self.path = None if path is None else printable(str(path))
        self.cause = printable(cause)
        super().__init__(f"{self.path}: {self.cause}" if self.path else self.cause)


class CheckFailed(Exception):
    """A verification ran on good input and its verdict is 'fail'."""
