"""``animbake attach BODY PART... -o OUT``: add parts bound to BODY's skeleton."""

from __future__ import annotations

import time

import click

from ..api.attach import AttachCommand
from ..text import printable
from .options import command_of, finish_report, json_opt, path_option, quiet_opt, set_quiet


@click.command("attach")
@click.argument("body")
@click.argument("parts", nargs=-1, required=True)
@path_option("-o", "--output", required=True, help="BODY with the parts (.glb or .gltf).")
@path_option("--map", "map_path", help="JSON object: part joint name -> body joint name.")
@click.option("--drop-unmapped", is_flag=True,
              help="Move the weights of part joints the body lacks to their nearest mapped "
                   "ancestor (default: an error).")
@click.option("--to", "to", default=None, metavar="JOINT",
              help="Parent unskinned parts to this body joint.")
@json_opt
@quiet_opt
def attach_cmd(body, parts, output, map_path, drop_unmapped, to, as_json, quiet):
    """Add PARTs' skinned meshes (with materials and textures) to BODY, rebound by joint name."""
    t0 = time.perf_counter()
    cmd = command_of(AttachCommand, click.get_current_context().params)
    set_quiet(quiet or as_json)
    rep = cmd.run()
    finish_report(rep, t0, as_json)
    if not (as_json or quiet):
        lines = [f"{printable(output)}: {len(rep['parts'])} part(s) attached in "
                 f"{rep['seconds']:.2f}s"]
        for pr in rep["parts"]:
            lines.append(f"  {printable(pr['file'])}: {len(pr['meshes'])} mesh(es)")
            for j in pr["joints"]:
                lines.append(f"    {printable(j['part_joint'] or '-')} -> "
                             f"{printable(j['body_joint'])}: inverse bind {j['inverse_bind']}")
            for d in pr["dropped"]:
                lines.append(f"    {printable(d['joint'])}: weights moved to "
                             f"{printable(d['moved_to'])}")
        click.echo("\n".join(lines), err=True)
