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

from animbake.anim.select import merge_clips
from animbake.baking.gltf_bake import BakeOptions, bake_gltf, model_diagonal, parse_tolerance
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


# -- every case at gltf-transform's error --------------------------------------

#: gltf-transform --tolerance settings tried per file; the one whose measured
#: error is nearest 0.1% of the diagonal is the case's setting
GT_CASE_SWEEP = ["0.00003", "0.0001", "0.0003", "0.001", "0.002", "0.004", "0.008"]
#: gltfpack -af settings tried (Hz; 0 keeps every source key)
GP_CASE_SWEEP = ["0", "30", "15", "5"]
TARGET_PCT = 0.1


def cases() -> list:
    """(label, file, animation) of every case: Fox's clips, CesiumMan's clips played
    together, two synthetic dance stand-ins (in place of the Mixamo dances) and the
    repo's other samples (every animation played together, or each alone where
    they override one another, as MorphStressTest's three clips on one mesh do)."""
    dance_a = rig("dance_35k_65j_18s", vertices=35000, joints=65, keys=433, duration=18.0)
    dance_b = rig("dance_b_20k_52j_15s", vertices=20000, joints=52, keys=361, duration=15.0,
                  seed=7, branching=2)
    fox = str(SAMPLES / "Fox.glb")
    out = [("Fox Walk", fox, "Walk"), ("Fox Run", fox, "Run"), ("Fox Survey", fox, "Survey"),
           ("CesiumMan --animation all", str(SAMPLES / "CesiumMan.glb"), "all"),
           ("dance A (stand-in)", dance_a, "0"), ("dance B (stand-in)", dance_b, "0")]
    for name in SAMPLE_SET[2:]:
        path, label = str(SAMPLES / name), name.split("/")[-1]
        clips = load(path).clips
        if merge_clips(clips)[1]:
            # the clips drive the same properties, so played together only the last one
            # shows (every error 0 whatever the others keep): each clip is its own case
            out += [(f"{label} {c.name or c.index}", path, str(c.index)) for c in clips]
        else:
            out.append((label, path, "all"))
    return out


def _selected(model, animation):
    """The clip played for ``animation``: one clip, or every clip merged ("all")."""
    if animation == "all":
        return merge_clips(model.clips)[0] if model.clips else None
    if animation.isdigit():
        return model.clips[int(animation)]
    return next(c for c in model.clips if c.name == animation)


_SOURCE_VERTICES: dict = {}  # (file, animation) -> (times, (F, V, 3) vertices)


def merged_error(src_path, out_path, animation) -> float:
    """Max vertex error of ``out_path`` against ``src_path`` for ``animation`` as it
    plays (all: every clip together), on every vertex of a 60 fps grid over the
    source's span (as three.js plays it) and at every source key time (where a
    LINEAR source's error peaks); the source's vertices computed once."""
    src, dst = load(str(src_path)), load(str(out_path))
    key = (str(src_path), animation)
    if key not in _SOURCE_VERTICES:
        cs = _selected(src, animation)
        keys = [ch.times for ch in cs.channels]
        t = np.unique(np.concatenate([np.arange(cs.start, cs.end, 1 / 60), [cs.end], *keys]))
        t = t[(t >= cs.start) & (t <= cs.end)]
        _SOURCE_VERTICES[key] = (t, np.concatenate(
            [_vertices(src, cs, t[s:s + 64]) for s in range(0, t.size, 64)]).astype(np.float64))
    t, va = _SOURCE_VERTICES[key]
    a, b = _bind_keys(src), _bind_keys(dst)
    lut = {r.tobytes(): i for i, r in enumerate(b)}
    idx = np.array([lut.get(r.tobytes(), -1) for r in a], np.int64)
    if (idx < 0).any():
        return float("nan")
    cd = _selected(dst, animation)
    e = 0.0
    for s in range(0, t.size, 64):
        vb = _vertices(dst, cd, t[s:s + 64])[:, idx]
        if vb.size:
            e = max(e, float(np.linalg.norm(va[s:s + 64] - vb, axis=-1).max()))
    return e


def _case_keys(path, animation) -> int:
    """Keys (sampler input counts) of the animation(s) ``animation`` in the file."""
    m = load(str(path))
    stats = anim_stats(m)
    if animation == "all":
        return sum(k for _, k, _ in stats)
    if animation.isdigit():
        return stats[int(animation)][1]
    return next(k for n, k, _ in stats if n == animation)


def _peer_runs(tool, src, d, settings, cases_of_file) -> dict:
    """setting -> (seconds, {case label: (keys, error)}) for one peer on one file."""
    runs = {}
    for s in settings:
        out = os.path.join(d, f"{tool}{s}.glb")
        if tool == "gltf-transform":
            cmd = [str(PEERS / "gltf-transform"), "resample", src, out, "--tolerance", s]
        else:
            cmd = [str(PEERS / "gltfpack"), "-i", src, "-o", out, "-noq", "-kn", "-km", "-ke",
                   "-vpf", "-af", s]
        dt = _run(cmd)
        runs[s] = (dt, {label: (_case_keys(out, anim), merged_error(src, out, anim))
                        for label, anim in cases_of_file})
    return runs


def _nearest(runs: dict, label: str, target: float):
    """The run whose error for ``label`` is nearest ``target`` (log scale)."""
    def dist(s):
        e = runs[s][1][label][1]
        return abs(np.log(max(e, 1e-12) / target)) if np.isfinite(e) else np.inf
    s = min(runs, key=dist)
    return s, runs[s]


def _smallest_within(runs: dict, label: str, bound: float):
    """The run with the fewest keys for ``label`` within ``bound`` (else the least error)."""
    ok = [s for s in runs if runs[s][1][label][1] <= bound * (1 + 1e-6)]
    if ok:
        s = min(ok, key=lambda s: runs[s][1][label][0])
        return s, runs[s], True
    s = min(runs, key=lambda s: runs[s][1][label][1])
    return s, runs[s], False


def at_peer_error() -> list:
    """Every case: gltf-transform at its setting nearest 0.1% of the diagonal, then
    animbake at the error gltf-transform reached (and gltfpack's smallest output
    within it). Returns the rows printed."""
    header(f"bake -o at gltf-transform's error (its --tolerance nearest {TARGET_PCT}% of the "
           "diagonal); error on every vertex at 60 fps and at the source keys, clips as they play")
    have = (PEERS / "gltf-transform").exists() and (PEERS / "gltfpack").exists()
    if not have:
        print("note: peers not installed (needs npm: `make reduce-peers`)")
        return []
    rows = []
    by_file: dict = {}
    for label, path, anim in cases():
        by_file.setdefault(path, []).append((label, anim))
    print(f"  {'case':<28} {'tool':<15} {'setting':<16} {'keys':>7} {'error % diag':>12} "
          f"{'time s':>7}")
    with tempfile.TemporaryDirectory() as d:
        for path, members in by_file.items():
            m = load(path)
            diag = model_diagonal(m)
            gt = _peer_runs("gltf-transform", path, d, GT_CASE_SWEEP, members)
            gp = _peer_runs("gltfpack", path, d, GP_CASE_SWEEP, members)
            for label, anim in members:
                s, (gdt, res) = _nearest(gt, label, TARGET_PCT / 100 * diag)
                gk, ge = res[label]
                out = os.path.join(d, "ab.glb")
                # at gltf-transform's error to the last bit (a rounded-down bound is stricter)
                dt = _run(ANIMBAKE + ["bake", path, "-o", out, "--animation", anim,
                                      "--tolerance", repr(float(ge)), "-q"])
                ak, ae = _case_keys(out, anim), merged_error(path, out, anim)
                ps, (pdt, pres), pok = _smallest_within(gp, label, ge)
                pk, pe = pres[label]
                row = {"case": label, "animbake": (ak, ae, dt), "gltf-transform": (gk, ge, gdt),
                       "gltfpack": (pk, pe, pdt), "diag": diag}
                rows.append(row)
                for tool, setting, (k, e, t) in (
                        ("animbake", f"-t {ge:.4g}", row["animbake"]),
                        ("gltf-transform", f"--tolerance {s}", row["gltf-transform"]),
                        ("gltfpack", f"-af {ps}" + ("" if pok else " >err"), row["gltfpack"])):
                    print(f"  {label if tool == 'animbake' else '':<28} {tool:<15} {setting:<16} "
                          f"{k:>7} {100 * e / diag:>12.4f} {t:>7.2f}")
    tot = {t: (sum(r[t][0] for r in rows), sum(r[t][2] for r in rows))
           for t in ("animbake", "gltf-transform", "gltfpack")}
    held = [r for r in rows if r["animbake"][1] <= r["gltf-transform"][1] * (1 + 1e-6)]
    wins = sum(r["animbake"][0] < r["gltf-transform"][0] for r in held)
    ties = sum(r["animbake"][0] == r["gltf-transform"][0] for r in held)
    print(f"  fewer keys than gltf-transform at no more error: {wins} of {len(rows)} cases, "
          f"as many: {ties}; "
          "keys / seconds in all: " + ", ".join(f"{t} {k} / {s:.1f}" for t, (k, s) in tot.items())
          + " (gltf-transform's and gltfpack's seconds: the chosen setting's run per case)")
    return rows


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
    at_peer_error()
    if "--sweep" in sys.argv:  # every sample at 0.1% and 0.5%, every mode, against both sweeps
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
