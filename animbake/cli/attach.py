"""``animbake attach BODY PART... -o OUT``: add parts bound to BODY's skeleton."""

from __future__ import annotations

import time

import click

from ..attach.attach import AttachOptions, attach
from ..modelcache import load  # every model read: the batch cache, protected files
from ..io.writer import check_model_path, write_model
from ..retarget.match import load_map
from ..text import printable
from .options import (diagnostics, finish_report, json_opt, path_option, quiet_opt,
                      set_quiet, warn)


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
    check_model_path(output)
    set_quiet(quiet or as_json)
    jm = load_map(map_path)
    b = load(body)
    diagnostics().extend(b.warnings)
    ps = []
    for p in parts:
        m = load(p)
        diagnostics().extend(m.warnings)
        ps.append(m)
    model, rep = attach(b, ps, AttachOptions(joint_map=jm, drop_unmapped=drop_unmapped, to=to,
                                             warn=warn))
    wr = write_model(model, output, {}, inputs=(body, *parts))
    rep["output"] = output
    rep["bytes_after"] = wr.bytes_after
    finish_report(rep, t0, as_json)
    if not (as_json or quiet):
        lines = [f"{printable(output)}: {len(ps)} part(s) attached in {rep['seconds']:.2f}s"]
        for pr in rep["parts"]:
            lines.append(f"  {printable(pr['file'])}: {len(pr['meshes'])} mesh(es)")
            for j in pr["joints"]:
                lines.append(f"    {printable(j['part_joint'] or '-')} -> "
                             f"{printable(j['body_joint'])}: inverse bind {j['inverse_bind']}")
            for d in pr["dropped"]:
                lines.append(f"    {printable(d['joint'])}: weights moved to "
                             f"{printable(d['moved_to'])}")
        click.echo("\n".join(lines), err=True)
