"""Sampling whole clips: the numpy oracle (one ``evaluate`` per
channel) against the compiled sampler (``anim/_interp.c``, one call per
clip), on 1 thread and on all threads. Prints figures, asserts nothing.

Cases: 200 rotation + 200 translation channels of 400 keys at 10,000 times,
with random keys (every slerp interval needs sin: the worst case) and with
smooth keys (a random walk of about 2 degrees per key: mostly the nlerp
branch, as in baked motion); and a dance-like clip (65 joints x 3 paths,
433 keys, 900 times). "pack" is the one-off packing of a clip (cached per
Clip object); "C" is a cached call, times sorted, and unsorted in brackets.

``python benchmarks/bench_interp.py`` runs it alone.
"""

from __future__ import annotations

import numpy as np

from common import best_of, header

from animbake import parallel  # noqa: E402
from animbake.anim import compiled  # noqa: E402
from animbake.anim.sample import sample_clip  # noqa: E402
from animbake.oracles import interp as oracle  # noqa: E402
from animbake.model import Channel, Clip  # noqa: E402


def _quats(rng, k: int, smooth: bool) -> np.ndarray:
    if not smooth:
        return rng.normal(size=(k, 4))
    # small rotations composed: about 2 degrees between keys
    q = np.empty((k, 4))
    q[0] = rng.normal(size=4)
    for i in range(1, k):
        q[i] = q[i - 1] + rng.normal(scale=0.012, size=4)
    return q


def clip(joints: int, keys: int, paths, smooth: bool, seed: int = 0) -> Clip:
    rng = np.random.default_rng(seed)
    chans = []
    for j in range(joints):
        t = np.sort(rng.uniform(0.0, 10.0, keys))
        for p in paths:
            v = _quats(rng, keys, smooth) if p == "rotation" else \
                np.cumsum(rng.normal(scale=0.01, size=(keys, 3)), 0)
            chans.append(Channel(j, p, "LINEAR", t, v))
    return Clip("bench", 0, chans)


def _threads(n):
    parallel.threads = lambda: n


def case(name: str, c: Clip, frames: int) -> None:
    t = np.linspace(-0.5, 10.5, frames)
    shuffled = np.random.default_rng(1).permutation(t)
    ref = best_of(lambda: oracle.sample_clip(c, t), 2)
    pack = best_of(lambda: compiled.pack(c.channels), 3)
    want = oracle.sample_clip(c, t)
    got = sample_clip(c, t)
    err = max(float(np.max(np.abs(got[k] - want[k]))) for k in want)
    same = sum(int(np.sum(got[k] != want[k])) for k in want)
    row = f"{name:<44} numpy {ref * 1e3:7.1f} ms  pack {pack * 1e3:5.1f} ms"
    for n in (1, default):
        _threads(n)
        sample_clip(c, t)
        s = best_of(lambda: sample_clip(c, t), 5)
        u = best_of(lambda: sample_clip(c, shuffled), 3)
        row += f"  C {n}t {s * 1e3:6.1f} ms ({u * 1e3:.1f})"
    print(row + f"  max|C-numpy| {err:.0e}, {same} samples differ")


def main() -> None:
    global default
    default = parallel.threads()
    header(f"interp: whole-clip sampling, numpy vs compiled ({default} threads)")
    for smooth in (False, True):
        case(f"200 rot + 200 tr x 400 keys, 10k t, {'smooth' if smooth else 'random'}",
             clip(200, 400, ("rotation", "translation"), smooth), 10_000)
    case("dance-like 65 x 3 paths, 433 keys, 900 t",
         clip(65, 433, ("translation", "rotation", "scale"), True), 900)
    parallel.threads = ORIG_THREADS


default = 1
ORIG_THREADS = parallel.threads

if __name__ == "__main__":
    main()
