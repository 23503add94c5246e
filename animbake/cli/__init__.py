"""The ``animbake`` command. Only this package imports click.

Library errors (:class:`~animbake.errors.AnimbakeError`) and click usage
errors both become exit code 1 and one line ``error: <what, where>`` on
stderr. Anything else is a bug: exit code 2, ``error: internal error ...``,
and a traceback only with ``ANIMBAKE_DEBUG=1``.
"""

from __future__ import annotations

import os
import sys
import traceback

import click

from .. import __version__
from ..errors import AnimbakeError


class AnimbakeGroup(click.Group):
    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        try:
            return super().main(args=args, prog_name=prog_name or "animbake",
                                complete_var=complete_var, standalone_mode=False, **extra)
        except click.exceptions.Exit as e:
            sys.exit(e.exit_code)
        except click.exceptions.Abort:
            _fail("aborted")
        except click.ClickException as e:
            _fail(e.format_message().replace("\n", " "))
        except AnimbakeError as e:
            _fail(str(e).replace("\n", " "))
        except MemoryError:
            _fail("out of memory")
        except KeyboardInterrupt:
            sys.exit(130)
        except BrokenPipeError:
            sys.exit(1)
        except Exception as e:  # a bug: say so, never a bare traceback
            if os.environ.get("ANIMBAKE_DEBUG"):
                traceback.print_exc()
            click.echo(f"error: internal error: {type(e).__name__}: {e} "
                       "(please report; ANIMBAKE_DEBUG=1 shows a traceback)", err=True)
            sys.exit(2)


def _fail(msg: str):
    click.echo(f"error: {msg}", err=True)
    sys.exit(1)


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


def main(argv=None):
    """Console-script entry point."""
    return cli.main(args=argv)
