"""Options shared by several commands, defined once (defaults from
:mod:`animbake.defaults`)."""

from __future__ import annotations

import contextvars
import json
import time

import click

from .. import defaults
from ..diagnostics import Diagnostics
from ..text import printable

_CURRENT: contextvars.ContextVar = contextvars.ContextVar("animbake_diagnostics", default=None)

model_arg = click.argument("model")  # checked by the reader (a bad file is exit 1, not usage)

def animation_option(default=defaults.ANIMATION,
                     help="Animation to play; 'all' plays every animation together "
                          "(later ones win)."):
    """``--animation/-a INDEX|NAME|all``; commands with their own default pass it."""
    return click.option("--animation", "-a", default=default, show_default=default is not None,
                        metavar="INDEX|NAME|all", help=help)


animation_opt = animation_option()


def path_option(*decls, help: str, required: bool = False):
    """An output or input file option (a file path, never a folder)."""
    return click.option(*decls, type=click.Path(dir_okay=False), default=None,
                        required=required, help=help)

fps_opt = click.option(
    "--fps", type=float, default=defaults.FPS, show_default=True,
    help="Frames per second of the frame grid.")

start_opt = click.option(
    "--start", type=float, default=None, help="First frame time in seconds [default: 0].")

end_opt = click.option(
    "--end", type=float, default=None,
    help="Last frame time in seconds [default: end of the selected animations].")

json_opt = click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")

quiet_opt = click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")

verbose_opt = click.option("--verbose", "-v", is_flag=True, help="Print more detail.")

device_opt = click.option(
    "--device", type=click.Choice(["auto", "gpu", "cpu"]), default="auto", show_default=True,
    help="Where to deform vertices: the GPU vertex shader (OpenGL) or the compiled CPU "
         "deformer; auto = gpu on a hardware renderer, cpu on a software one (llvmpipe).")


#: click parameters that only shape what the command prints (not part of its command object)
PRESENTATION = ("as_json", "quiet", "verbose", "progress")
#: click parameter -> command-object field, where the names differ
_FIELDS = {"time_": "time", "map_path": "joint_map"}


def command_of(cls, params: dict, **extra):
    """The command object (:mod:`animbake.api`) of a command's parsed click
    parameters: the one mapping from options to the API, used by each command
    and by ``batch`` for its job lines."""
    kw = {_FIELDS.get(k, k): v for k, v in params.items() if k not in PRESENTATION}
    return cls(**kw, **extra)


def diagnostics() -> Diagnostics:
    """The current command's :class:`~animbake.diagnostics.Diagnostics` (made by the group)."""
    d = _CURRENT.get()
    if d is None:  # a command invoked outside the group (tests calling it directly)
        d = Diagnostics(sink=lambda s: click.echo(printable(s), err=True))
        _CURRENT.set(d)
    return d


def warn(msg: str, kind: str | None = None) -> None:
    """Record a warning; it is printed once per kind, with a count, when the command ends."""
    diagnostics().warn(msg, kind)


def note(msg: str, kind: str | None = None) -> None:
    """Record a ``note:`` line (advice, not a problem)."""
    diagnostics().note(msg, kind)


def say(text: str) -> None:
    """Print a report line (or block) on stderr: data from a file, so never raw
    control characters."""
    click.echo("\n".join(printable(line) for line in text.split("\n")), err=True)


def set_quiet(quiet: bool) -> None:
    """``--quiet``/``--json``: collect warnings (for JSON) but print none."""
    diagnostics().quiet = bool(quiet)


# --skinning: bake --vertices/--vat and render
skinning_opt = click.option(
    "--skinning", type=click.Choice(["lbs", "dqs"]), default="lbs", show_default=True,
    help="Linear blend skinning (the glTF rule) or dual quaternions (no candy-wrapper "
         "collapse; scale and shear applied before the rigid part).")


def finish_report(report: dict, t0: float, as_json: bool) -> dict:
    """A command's report completed with its time and warnings, and printed as
    JSON on stdout with ``--json``."""
    report["seconds"] = time.perf_counter() - t0
    report["warnings"] = diagnostics().as_list()
    if as_json:
        click.echo(json.dumps(report, indent=2))
    return report
