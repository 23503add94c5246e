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

import importlib
import os
import sys
import traceback
import warnings

from ..capacity import (address_space_limit, address_space_note, human,
                        limit_threads_under_rlimit)

limit_threads_under_rlimit()  # before numpy loads: no BLAS thread buffers under ulimit -v

import click  # noqa: E402

from .. import __version__, backend, environment
from ..diagnostics import Diagnostics
from ..errors import AnimbakeError, AnimbakeNote, AnimbakeWarning, UsageError
from ..api.context import command_line
from ..defaults import MAX_ERROR_CHARS
from ..text import clip_line, printable
from . import options


class AnimbakeGroup(click.Group):
    def parse_args(self, ctx, args):
        # bare `animbake`: the help on stdout, exit 0 -- click 8.2+ raises a
        # usage error for a group called with no arguments; 8.1 printed it
        if not args and self.no_args_is_help and not ctx.resilient_parsing:
            click.echo(ctx.get_help(), color=ctx.color)
            ctx.exit()
        return super().parse_args(ctx, args)

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        diag = Diagnostics(sink=_say)
        token = options._CURRENT.set(diag)
        caught = warnings.catch_warnings()
        caught.__enter__()
        try:
            _route_warnings(diag)
            with command_line():
                rv = super().main(args=args, prog_name=prog_name or "animbake",
                                  complete_var=complete_var, standalone_mode=False, **extra)
            _flush_stdout()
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
            _fail(diag, address_space_note())
        except RuntimeError as e:
            if "can't start new thread" not in str(e):
                _internal(diag, e)
            _fail(diag, "cannot start a thread: " + address_space_note())
        except KeyboardInterrupt:
            sys.exit(130)
        except BrokenPipeError:
            sys.exit(1)
        except OSError as e:
            if _from_echo(e) and _stdout_failed():  # info > /dev/full: say the output is lost
                _fail(diag, f"cannot write to standard output ({e.strerror or e})")
            _internal(diag, e)
        except Exception as e:  # a bug: say so, never a bare traceback
            _internal(diag, e)
        finally:
            caught.__exit__(None, None, None)
            options._CURRENT.reset(token)


def _route_warnings(diag: Diagnostics) -> None:
    """Send the API's warnings and notes to ``diag`` (printed once per kind
    when the command ends); any other warning goes where it went before."""
    shown = warnings.showwarning
    warnings.simplefilter("always", AnimbakeWarning)

    def show(message, category, filename, lineno, file=None, line=None):
        if isinstance(message, AnimbakeNote):
            diag.note(str(message), message.kind)
        elif isinstance(message, AnimbakeWarning):
            diag.warn(str(message), message.kind)
        else:
            shown(message, category, filename, lineno, file, line)
    warnings.showwarning = show


def _flush_stdout() -> None:
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as e:
        _stdout_failed()
        raise AnimbakeError(f"cannot write to standard output ({e.strerror or e})") from None


def _from_echo(e: BaseException) -> bool:
    """Whether ``e`` was raised while ``click.echo`` wrote the command's output."""
    tb = e.__traceback__
    while tb is not None:
        f = tb.tb_frame
        if f.f_code.co_name == "echo" and f.f_globals.get("__name__") == "click.utils":
            return True
        tb = tb.tb_next
    return False


def _stdout_failed() -> bool:
    """Point a failed stdout at /dev/null, so that the interpreter's own
    flush at exit does not fail again; True (the failure is reported)."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
        sys.stdout.flush()
    except (OSError, ValueError, AttributeError):
        pass
    return True


def _internal(diag: Diagnostics, e: BaseException):
    if environment.debug():
        traceback.print_exc()
    _fail(diag, f"internal error: {type(e).__name__}: {e} "
          "(please report; ANIMBAKE_DEBUG=1 shows a traceback)", 3)


def _say(line: str) -> None:
    click.echo(printable(line), err=True)


def _fail(diag: Diagnostics, msg: str, code: int = 1):
    diag.flush()
    # names and URIs from a file are data: never raw control characters on a terminal
    # at most about MAX_ERROR_CHARS: long quoted values are cut, with their length
    click.echo(clip_line(f"error: {printable(msg)}", MAX_ERROR_CHARS), err=True)
    sys.exit(code)


#: command name -> "module:attribute" of the click command in this package.
#: Modules are imported only when their command runs, so a call pays only for
#: what it uses (batch scripts call animbake thousands of times).
COMMANDS = {
    "info": "info:info",
    "bake": "bake:bake",
    "render": "render:render",
    "curves": "curves:curves",
    "batch": "batch:batch",
    "retarget": "retarget:retarget_cmd",
    "attach": "attach:attach_cmd",
}


class LazyGroup(AnimbakeGroup):
    def list_commands(self, ctx):
        return sorted(set(COMMANDS) | set(self.commands))

    def get_command(self, ctx, name):
        if name not in self.commands and name in COMMANDS:
            mod, attr = COMMANDS[name].split(":")
            self.commands[name] = getattr(importlib.import_module(f"{__name__}.{mod}"), attr)
        return self.commands.get(name)


def version_text() -> str:
    """``animbake --version``: the version, the kernels in use (compiled, or
    the numpy fallback) and the Python."""
    py = ".".join(str(v) for v in sys.version_info[:3])
    return f"animbake {__version__} (kernels: {backend.in_use()}; Python {py})"


def _version(ctx, param, value):
    if value and not ctx.resilient_parsing:
        click.echo(version_text())
        ctx.exit()


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-V", "--version", is_flag=True, expose_value=False, is_eager=True,
              callback=_version, help="Show the version and the kernels in use, and exit.")
def cli():
    """Bake and render glTF 2.0 animation, headless."""
    environment.check()  # a bad ANIMBAKE_* value: exit 2 before any work
    if backend.requested() == "compiled":
        backend.kernels()  # ANIMBAKE_BACKEND=compiled and one is not built: exit 1 now


#: set in the child that :func:`main` runs under an address-space limit
SUPERVISED = "ANIMBAKE_SUPERVISED"


def main(argv=None):
    """Console-script entry point.

    Under ``ulimit -v`` a native library (Mesa's shader compiler, OpenBLAS)
    that runs out of address space may crash the process instead of raising,
    depending on where the allocation fails. There the command runs in a child
    process under the same limit, and a child killed by a signal still ends
    with one ``error:`` line (exit 1) instead of a bare "Segmentation fault".
    """
    if argv is None and os.environ.get(SUPERVISED) != "1" and \
            address_space_limit() is not None:
        sys.exit(_supervise())
    return cli.main(args=argv)


def _supervise() -> int:
    import signal
    import subprocess
    env = dict(os.environ, **{SUPERVISED: "1"})
    try:
        code = subprocess.call([sys.executable, "-m", "animbake", *sys.argv[1:]], env=env)
    except KeyboardInterrupt:
        return 130
    except OSError as e:  # no room even to start the child
        print(f"error: cannot start animbake under the address-space limit of "
              f"{human(address_space_limit())} (ulimit -v): {e.strerror or e}; raise the "
              "limit", file=sys.stderr)
        return 1
    if code >= 0:
        return code
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = f"signal {-code}"
    if name in ("SIGINT", "SIGTERM", "SIGKILL", "SIGHUP", "SIGPIPE"):
        return 128 - code  # stopped from outside: as a shell reports it
    print(f"error: a native library crashed ({name}) under the address-space limit of "
          f"{human(address_space_limit())} (ulimit -v); raise the limit (nothing was "
          "written in place of an output)", file=sys.stderr)
    return 1
