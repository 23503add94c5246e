"""The ``animbake`` command. Only this package imports click.

Exit codes (the README's table):

* 0: done;
* 1: bad input (a broken or hostile file, data that cannot be written): one
  line ``error: <what, where>`` on stderr, from
  :class:`~animbake.errors.AnimbakeError`;
* 2: a usage error (an unknown option, a bad value, options that contradict
  each other): ``error: ...`` too, from click's ``UsageError`` or
  :class:`~animbake.errors.UsageError`;
* 3: a bug: ``error: internal error ...``, with a traceback only when
  ``ANIMBAKE_DEBUG=1``.

Warnings are collected in one :class:`~animbake.diagnostics.Diagnostics`
per command and printed once per kind when it ends (before the error line
when it fails).
"""

from __future__ import annotations

import os
import sys
import traceback

import click

from .. import __version__
from ..diagnostics import Diagnostics
from ..errors import AnimbakeError, UsageError
from ..text import printable
from . import options


class AnimbakeGroup(click.Group):
    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        diag = Diagnostics(sink=_say)
        token = options._CURRENT.set(diag)
        try:
            rv = super().main(args=args, prog_name=prog_name or "animbake",
                              complete_var=complete_var, standalone_mode=False, **extra)
            diag.flush()
            return rv
        except click.exceptions.Exit as e:
            diag.flush()
            sys.exit(e.exit_code)
        except click.exceptions.Abort:
            _fail(diag, "aborted")
        except click.UsageError as e:
            _fail(diag, e.format_message().replace("\n", " "), 2)
        except click.ClickException as e:
            _fail(diag, e.format_message().replace("\n", " "))
        except UsageError as e:
            _fail(diag, str(e).replace("\n", " "), 2)
        except AnimbakeError as e:
            _fail(diag, str(e).replace("\n", " "))
        except MemoryError:
            _fail(diag, "out of memory")
        except KeyboardInterrupt:
            sys.exit(130)
        except BrokenPipeError:
            sys.exit(1)
        except Exception as e:  # a bug: say so, never a bare traceback
            if os.environ.get("ANIMBAKE_DEBUG"):
                traceback.print_exc()
            _fail(diag, f"internal error: {type(e).__name__}: {e} "
                  "(please report; ANIMBAKE_DEBUG=1 shows a traceback)", 3)
        finally:
            options._CURRENT.reset(token)


def _say(line: str) -> None:
    click.echo(printable(line), err=True)


def _fail(diag: Diagnostics, msg: str, code: int = 1):
    diag.flush()
    # names and URIs from a file are data: never raw control characters on a terminal
    click.echo(f"error: {printable(msg)}", err=True)
    sys.exit(code)


@click.group(cls=AnimbakeGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="animbake")
def cli():
    """Bake and render glTF 2.0 animation, headless."""


from . import bake as _bake  # noqa: E402
from . import curves as _curves  # noqa: E402
from . import info as _info  # noqa: E402
from . import render as _render  # noqa: E402

cli.add_command(_info.info)
cli.add_command(_bake.bake)
cli.add_command(_render.render)
cli.add_command(_curves.curves)
from . import retarget as _retarget  # noqa: E402
cli.add_command(_retarget.retarget_cmd, "retarget")
from . import attach as _attach  # noqa: E402
cli.add_command(_attach.attach_cmd, "attach")


def main(argv=None):
    """Console-script entry point."""
    return cli.main(args=argv)
