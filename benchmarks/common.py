"""Shared helpers for the benchmarks: timing and the synthetic rigs."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
sys.path.insert(0, str(ROOT / "tests"))

from gltfbuild import synthetic_rig  # noqa: E402

CACHE = ROOT / "benchmarks" / ".cache"


def byte_compiled() -> None:
    """Time animbake as a pip install runs it: from byte-compiled modules.

    ``pip install`` writes every module's ``.pyc``; a source checkout under
    ``PYTHONDONTWRITEBYTECODE`` (as some CI images and sandboxes set) would
    instead compile ~250 modules in every timed process (~0.3 s). So this
    compiles the tree's ``animbake/`` once (``__pycache__/``, ignored by git)
    and lets the timed processes read it. The peers' installs (npm, the f3d
    venv) are compiled or native already.
    """
    import subprocess
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "animbake")],
                   check=True, env=os.environ)


def rig(name: str, **kw) -> str:
    """Path of a synthetic rig, built once and cached."""
    CACHE.mkdir(exist_ok=True)
    p = CACHE / f"{name}.glb"
    if not p.exists():
        synthetic_rig(str(p), **kw)
    return str(p)


def best_of(fn, repeat: int = 3) -> float:
    """Best wall time of ``repeat`` runs, in seconds."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def header(title: str) -> None:
    print(f"\n== {title}")


def timed_bake(path: str, **options):
    """``bake_gltf`` of the model at ``path`` into a scratch file: (report, seconds),
    the load not counted."""
    import tempfile

    from animbake.baking.gltf_bake import BakeOptions, bake_gltf
    from animbake.io import load
    m = load(path)
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        r = bake_gltf(m, BakeOptions(**options), os.path.join(d, "o.glb"))
        return r, time.perf_counter() - t
