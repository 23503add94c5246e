"""The exception types that reach the user.

Every error caused by bad input (a broken file, data that cannot be written)
is an :class:`AnimbakeError`: exit code 1 and a single line
``error: <what, where>`` on stderr. An option that is out of range or
contradicts another is a :class:`UsageError`: the same line, exit code 2.
Anything else that escapes is a bug in animbake and is reported as such
(exit code 3).
"""


class AnimbakeError(Exception):
    """Bad input or an impossible request; the message says what and where."""


class UsageError(AnimbakeError):
    """An option out of its range, or options that contradict each other (exit 2).

    The message names the option and what it allows, e.g.
    ``--fps 1e308: must be a number in (0, 100000]``.
    """


class GLUnavailableError(AnimbakeError):
    """No usable OpenGL context could be created."""


class AnimbakeWarning(UserWarning):
    """A problem animbake worked around (``warning:`` on the command line).

    Raised through :mod:`warnings`, so a script filters or records them as
    usual; ``kind`` groups messages that differ only in indices and numbers
    (the command line prints one line per kind, with a count).
    """

    def __init__(self, message: str, kind: str | None = None):
        super().__init__(message)
        self.kind = kind


class AnimbakeNote(AnimbakeWarning):
    """Advice, not a problem (``note:`` on the command line)."""
