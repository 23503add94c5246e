"""bake -o key reduction against its peers: gltf-transform resample and gltfpack.

Per sample and clip, at 0.1% and 0.5% of the bounding-box diagonal: keys,
animation bytes (key times + values of the animation samplers), the max
vertex error against the source measured by our own dense evaluator (every
vertex, at every source key, every output key, the midpoints between output
keys and a 60 fps grid) on every tool's output, and whole-process time.

The peers have no error bound in model units, so each is run over a sweep of
its own setting (gltf-transform ``--tolerance``, gltfpack ``-af`` Hz), and the
smallest output whose measured max error is within T is shown (marked ``>T``
when none is). gltfpack runs with ``-noq -kn -km -ke -vpf`` (no quantisation,
keep named nodes, materials, extras, float positions) so that only its
animation processing differs; vertices are matched by their bind positions,
so a peer that merges or reorders vertices is still measured, and a changed
vertex/node count or clip length is reported.

Also: the speed of our reduction on synthetic stand-ins for the issue's dance
(35k vertices, 65 joints, 18 s at 24 fps) and a 200-joint, 10 000-frame clip.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from common import ROOT, SAMPLES, header, rig, timed_bake

from animbake.baking.gltf_bake import BakeOptions, bake_gltf, parse_tolerance
from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.skin.deformer import deform

PEERS = ROOT / "tools" / "reduce-peers" / "node_modules" / ".bin"
ANIMBAKE = [sys.executable, "-m", "animbake"]
GT_SWEEP = ["0.0001", "0.0003", "0.001", "0.003", "0.01", "0.03"]
GP_SWEEP = ["0", "30", "15", "10", "5"]
SAMPLE_SET = ["Fox.glb", "CesiumMan.glb", "MorphStressTest.gltf",
              "blender-io/01_cs_morph/01_cs_morph.gltf",
              "blender-io/01_cs_rotate/01_cs_rotate.gltf",
              "blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf"]


def anim_stats(model) -> list:
    """Per animation: (name, keys, bytes) of its samplers (shared accessors once)."""
    doc = model.gltf
    accs = doc.get("accessors", [])
    size = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
    ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
    out = []
    for a in doc.get("animations", []):
        used, keys = set(), 0
        for s in a.get("samplers", []):
            used.update((s["input"], s["output"]))
            keys += accs[s["input"]]["count"]
        b = sum(accs[i]["count"] * size[accs[i]["componentType"]] * ncomp[accs[i]["type"]]
                for i in used)
        out.append((a.get("name", ""), keys, int(b)))
    return out


def _bind_keys(model):
    """Concatenated bind positions of the drawn vertices, as hashable rows."""
    rows = []
    for inst in model.instances():
        for p in model.meshes[inst.mesh].primitives:
            rows.append(np.round(p.positions.astype(np.float64), 5))
    return np.concatenate(rows, 0) if rows else np.zeros((0, 3))


def _vertices(model, clip, t):
    ev = Evaluation.from_clip(model, clip, t)
    parts = [d.positions for inst in ev.instances for d in deform(ev, inst, False)]
    return np.concatenate(parts, 1) if parts else np.zeros((t.size, 0, 3), np.float32)


def dense_errors(src_path, out_path) -> tuple[list, str]:
    """Per source clip, max vertex error of the output's clip of the same name."""
    src, dst = load(str(src_path)), load(str(out_path))
    a, b = _bind_keys(src), _bind_keys(dst)
    lut = {r.tobytes(): i for i, r in enumerate(b)}
    idx = np.array([lut.get(r.tobytes(), -1) for r in a], np.int64)
    note = ""
    if a.shape[0] != b.shape[0]:
        note = f"vertices {a.shape[0]}->{b.shape[0]}"
    if src.rig.count != dst.rig.count:
        note += f" nodes {src.rig.count}->{dst.rig.count}"
    names = [c.name for c in src.clips]
    unique = all(names) and len(set(names)) == len(names)
    by_name = {c.name: c for c in dst.clips}
    errs = []
    for k, cs in enumerate(src.clips):
        # by name where the names identify the clips, else by position
        cd = by_name.get(cs.name) if unique else (dst.clips[k] if k < len(dst.clips) else None)
        if cd is None or (idx < 0).any():
            errs.append(float("nan"))
            continue
        if abs(cd.end - cs.end) > 1e-4 or abs(cd.start - cs.start) > 1e-4:
            note += f" {cs.name or cs.index}: {cs.start:.3g}-{cs.end:.3g}s->" \
                    f"{cd.start:.3g}-{cd.end:.3g}s"
        parts = [c.times for c in cs.channels] + [c.times for c in cd.channels]
        parts += [0.5 * (c.times[1:] + c.times[:-1]) for c in cd.channels]
        parts += [np.arange(cs.start, cs.end, 1 / 60), np.array([cs.start, cs.end])]
        t = np.unique(np.concatenate(parts))
        t = t[(t >= cs.start) & (t <= cs.end)]
        e = 0.0
        for s in range(0, t.size, 128):
            va = _vertices(src, cs, t[s:s + 128])
            vb = _vertices(dst, cd, t[s:s + 128])[:, idx]
            if va.size:
                e = max(e, float(np.linalg.norm(va.astype(np.float64) - vb, axis=-1).max()))
        errs.append(e)
    return errs, note.strip()


def _run(cmd) -> float:
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    dt = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))}: {r.stderr.strip()[-300:]}")
    return dt


def _measure(src, out, seconds, setting):
    errs, note = dense_errors(src, out)
    stats = anim_stats(load(str(out)))
    return {"setting": setting, "seconds": seconds, "errors": errs, "stats": stats,
            "note": note, "max": float(np.nanmax(errs)) if errs else 0.0}


def _pick(runs, T):
    ok = [r for r in runs if r["max"] <= T * (1 + 1e-6)]
    if ok:
        return min(ok, key=lambda r: sum(s[2] for s in r["stats"])), True
    return min(runs, key=lambda r: r["max"]), False


def compare(name: str, d: str) -> None:
    src = SAMPLES / name
    m = load(str(src))
    base = anim_stats(m)
    peers = {}
    have_peers = (PEERS / "gltf-transform").exists() and (PEERS / "gltfpack").exists()
    if have_peers:
        gt, gp = [], []
        for tol in GT_SWEEP:
            out = os.path.join(d, f"gt{tol}.glb")
            dt = _run([str(PEERS / "gltf-transform"), "resample", str(src), out,
                       "--tolerance", tol])
            gt.append(_measure(src, out, dt, f"--tolerance {tol}"))
        for hz in GP_SWEEP:
            out = os.path.join(d, f"gp{hz}.glb")
            dt = _run([str(PEERS / "gltfpack"), "-i", str(src), "-o", out, "-noq", "-kn",
                       "-km", "-ke", "-vpf", "-af", hz])
            gp.append(_measure(src, out, dt, f"-af {hz}"))
        peers = {"gltf-transform": gt, "gltfpack": gp}
    for pct in ("0.1%", "0.5%"):
        T, _ = parse_tolerance(pct, m)
        rows = {}
        for interp in ("auto", "cubic"):
            for q in ((), ("--quantize",)):
                out = os.path.join(d, f"ab_{interp}{len(q)}.glb")
                dt = _run(ANIMBAKE + ["bake", str(src), "-o", out, "--tolerance", pct,
                                      "--interpolation", interp, "-q", *q])
                rows[f"animbake {interp}{' -q16' if q else ''}"] = \
                    (_measure(src, out, dt, f"{interp}{' quantize' if q else ''}"), True)
        for peer, runs in peers.items():
            rows[peer] = _pick(runs, T)
        print(f"\n{name}  T = {pct} = {T:.4g}   (source keys / bytes per clip: "
              + ", ".join(f"{n or i}: {k}/{b}" for i, (n, k, b) in enumerate(base)) + ")")
        print(f"  {'tool':<22} {'setting':<18} {'clip':<14} {'keys':>7} {'anim bytes':>10} "
              f"{'max err':>9} {'% diag':>7} {'time s':>7}")
        for tool, (r, ok) in rows.items():
            for i, (n, k, b) in enumerate(r["stats"]):
                e = r["errors"][i] if i < len(r["errors"]) else float("nan")
                flag = "" if ok else " >T"
                print(f"  {tool:<22} {r['setting']:<18} {(n or str(i))[:14]:<14} {k:>7} {b:>10} "
                      f"{e:>9.4g} {100 * e / (T / float(pct[:-1]) * 100):>7.3f}"
                      f"{r['seconds']:>7.2f}{flag}" if i == 0 else
                      f"  {'':<22} {'':<18} {(n or str(i))[:14]:<14} {k:>7} {b:>10} "
                      f"{e:>9.4g} {100 * e / (T / float(pct[:-1]) * 100):>7.3f}")
            tk = sum(s[1] for s in r["stats"])
            tb = sum(s[2] for s in r["stats"])
            print(f"  {tool:<22} {'total':<18} {'':<14} {tk:>7} {tb:>10} {r['max']:>9.4g}"
                  + (f"   [{r['note']}]" if r["note"] else ""))


def speed(label, path, tol, fps=None):
    r, dt = timed_bake(path, tolerance=tol, fps=fps)
    kb, ka = sum(r.keys_before.values()), sum(r.keys_after.values())
    print(f"  {label:<34} fps {fps or 'source'} tol {tol:>5} | {kb:>8} -> {ka:>7} keys | max err "
          f"{r.max_error:9.3g} (T {r.tolerance:8.3g}) | {dt:7.2f} s in-process, of which "
          f"final all-vertex check {sum(a.get('check_seconds', 0) for a in r.animations):.2f} s")


def main():
    header("bake -o key reduction vs gltf-transform resample and gltfpack")
    if not (PEERS / "gltf-transform").exists():
        print("note: peers not installed (needs npm: `make reduce-peers`); animbake only")
    with tempfile.TemporaryDirectory() as d:
        for name in SAMPLE_SET:
            try:
                compare(name, d)
            except RuntimeError as e:
                print(f"  {name}: {e}")
    header("bake -o reduction speed (synthetic stand-ins, see README)")
    dance = rig("dance_35k_65j_18s", vertices=35000, joints=65, keys=433, duration=18.0)
    speed("35k verts, 65 joints, 18 s @ 24 fps", dance, "0.1%")
    # the same rig as bench_bake: 400 keys per track over 333 s, baked at 30 fps
    big = rig("synthetic_200j_10k", vertices=2000, joints=200, keys=400,
              duration=10000 / 30)
    speed("200 joints, 10 000 frames", big, "0", fps=30)
    speed("200 joints, 10 000 frames", big, "0.5%", fps=30)
    hierarchy_scaling()
    if shutil.which("node") is None:
        print("note: Node.js not found; peers skipped")


if __name__ == "__main__" and "--chains" not in sys.argv:
    main()


def chain(n: int, path: str) -> str:
    """A chain of n nodes (each 0.01 along +y), every 10th with a rotation track of 24 keys."""
    from gltfbuild import Builder
    b = Builder()
    b.doc["nodes"] = [{"translation": [0, 0.01, 0], **({"children": [i + 1]} if i + 1 < n else {})}
                      for i in range(n)]
    b.doc["scenes"] = [{"nodes": [0]}]
    t = np.linspace(0, 1, 24)
    chans = []
    for i in range(0, n, 10):
        a = 0.01 * np.sin(2 * np.pi * t + i)
        q = np.stack([0 * t, 0 * t, np.sin(a / 2), np.cos(a / 2)], 1)
        chans.append((i, "rotation", t, q, "LINEAR"))
    b.animation(chans)
    return b.save(path)


def hierarchy_scaling(sizes=(1000, 2000, 4000, 8000, 16000)) -> None:
    header("bake -o --tolerance 0.1% over hierarchy depth (chains; in-process reduce + write)")
    with tempfile.TemporaryDirectory() as d:
        for n in sizes:
            p = chain(n, os.path.join(d, f"chain{n}.glb"))
            m = load(p)
            t = time.perf_counter()
            r = bake_gltf(m, BakeOptions(tolerance="0.1%"), os.path.join(d, "o.glb"))
            dt = time.perf_counter() - t
            print(f"  chain of {n:>6} nodes: {sum(r.keys_before.values()):>7} -> "
                  f"{sum(r.keys_after.values()):>7} keys, {dt:6.2f} s ({1e6 * dt / n:6.1f} us/node)")


if __name__ == "__main__" and "--chains" in sys.argv:
    hierarchy_scaling()
