"""``animbake retarget SOURCE TARGET -o OUT``: play SOURCE's animations on TARGET."""

from __future__ import annotations

import time

import click

from ..api.retarget import RetargetCommand
from ..retargeting.retarget import RetargetOptions
from ..text import printable
from .options import command_of, finish_report, json_opt, path_option, quiet_opt, set_quiet

_R = RetargetOptions()


@click.command("retarget")
@click.argument("source")
@click.argument("target")
@path_option("-o", "--output", required=True, help="The target with the new animations "
             "(.glb, or .gltf + .bin).")
@click.option("--animation", "-a", default="all", show_default=True, metavar="INDEX|NAME|all",
              help="Source animations to retarget.")
@path_option("--map", "map_path", help="JSON object: source joint name -> target joint name "
             "(overrides the name match).")
@click.option("--replace/--no-replace", default=None, help="Drop (or keep) the target's own "
              "animations [default: drop them only when none of them plays anything].")
@click.option("--scale-root", default=_R.scale_root, show_default=True, metavar="auto|none|F",
              help="Root translation scale: the hip-height ratio, 1, or F.")
@click.option("--foot-lock", is_flag=True, help="Keep feet planted through the source's "
              "contacts (two-bone IK on the legs).")
@click.option("--feet", default=None, metavar="L,R", help="Left and right foot joints "
              "[default: found by name].")
@click.option("--contact-speed", type=float, default=_R.contact_speed, show_default=True,
              help="Contact: foot speed below this many hip heights per second ...")
@click.option("--contact-height", type=float, default=_R.contact_height, show_default=True,
              help="... and height within this fraction of the hip height of its lowest.")
@click.option("--blend-frames", type=int, default=_R.blend_frames, show_default=True,
              help="Frames the foot-lock fades in and out over.")
@click.option("--fps", type=float, default=None,
              help="Key rate of the new tracks [default: the source's key rate, else 30].")
@click.option("--tolerance", default=_R.tolerance, show_default=True, metavar="T|T%",
              help="Reduce keys while the measured error stays <= T (as bake -o).")
@json_opt
@quiet_opt
def retarget_cmd(source, target, output, animation, map_path, replace, scale_root, foot_lock,
                 feet, contact_speed, contact_height, blend_frames, fps, tolerance, as_json,
                 quiet):
    """Retarget SOURCE's animations onto TARGET (joints matched by name)."""
    t0 = time.perf_counter()
    cmd = command_of(RetargetCommand, click.get_current_context().params)
    set_quiet(quiet or as_json)
    rep = cmd.run()
    finish_report(rep, t0, as_json)
    if not (as_json or quiet):
        click.echo(format_report(rep), err=True)


def format_report(r: dict) -> str:
    p = printable
    lines = [f"{p(r['output'])}: {len(r['animations'])} animation(s) retargeted in "
             f"{r['seconds']:.2f}s, root scale {r['root_scale']:.4g}",
             f"  mapping ({len(r['mapping'])} joints):"]
    for m in r["mapping"]:
        how = " (--map)" if m["how"] == "map" else ""
        lines.append(f"    {p(m['source'])} -> {p(m['target'])}{how}")
    if r["unmatched_source"]:
        lines.append("  unmatched source joints: " + ", ".join(map(p, r["unmatched_source"])))
    if r["unmatched_target"]:
        lines.append("  unmatched target joints (rest pose): "
                     + ", ".join(map(p, r["unmatched_target"])))
    for a in r["animations"]:
        idx = f"animation {a['index']} " if "index" in a else ""
        lines.append(f"  {idx}{p(a['name']) or '-'}: {a['frames']} frames at {a['fps']:g} fps, "
                     f"{a['tracks']} tracks, {a['keys']} keys")
        g = a.get("ground")
        if g:
            lines.append(f"    ground contact: hips moved {g['hip_offset_median']:+.4g} "
                         f"vertically (median), at most {g['hip_offset_max']:.4g}, through "
                         f"{', '.join(map(p, g['joints']))}")
        lines.extend("    " + ln for ln in foot_lock_lines(a.get("foot_lock")))
    if r.get("replaced_why"):
        lines.append(f"  target's own animations: {p(r['replaced_why'])}")
    note = (r.get("playback") or {}).get("note")
    if note:
        lines.append(f"  note: {p(note)}")
    return "\n".join(lines)


def foot_lock_lines(info) -> list[str]:
    """The ``--foot-lock`` figures of one animation: one line per foot and a total.

    Slide is the horizontal distance the foot travels between consecutive contact
    frames, in the target's units, before (plain retarget) and after the lock.
    """
    if not info:
        return []
    p = printable
    out = []
    for fl in info:
        if not fl["contacts"]:
            out.append(f"foot lock {p(fl['foot'])}: no contact found (raise --contact-speed "
                       "or --contact-height)")
            continue
        out.append(f"foot lock {p(fl['foot'])}: {fl['contacts']} contact(s) over "
                   f"{fl['contact_frames']} frames, slide {fl['slide_before']:.4g} -> "
                   f"{fl['slide_after']:.4g}, IK miss at most {fl['max_ik_miss']:.3g}")
    before = sum(f["slide_before"] for f in info)
    after = sum(f["slide_after"] for f in info)
    if before > 0:
        out.append(f"foot lock total: slide {before:.4g} -> {after:.4g} "
                   f"({100 * (1 - after / before):.1f}% less)")
    return out
