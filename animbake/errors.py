"""The one exception type that reaches the user.

Every error caused by bad input (a broken file, an impossible option) is an
:class:`AnimbakeError`. The CLI turns it into exit code 1 and a single line
``error: <what, where>`` on stderr. Anything else that escapes is a bug in
animbake and is reported as such (exit code 2).
"""


class AnimbakeError(Exception):
    """Bad input or an impossible request; the message says what and where."""


class GLUnavailableError(AnimbakeError):
    """No usable OpenGL context could be created."""
