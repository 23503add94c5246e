"""The numpy fallback's cost: whole commands, as a user runs them, on the
compiled kernels and on their numpy oracles (``ANIMBAKE_BACKEND=numpy``: what
an install without a C compiler runs), side by side. Best of 2 process runs."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from common import ROOT, SAMPLES, header, rig

import animbake  # noqa: E402


def _env(backend: str) -> dict:
    env = dict(os.environ, ANIMBAKE_BACKEND=backend)
    # the animbake this benchmark imports (a source tree or the installed package)
    env["PYTHONPATH"] = os.pathsep.join(
        [os.path.dirname(os.path.dirname(os.path.abspath(animbake.__file__)))]
        + [p for p in [os.environ.get("PYTHONPATH")] if p])
    return env


def _time(argv: list[str], backend: str, repeat: int = 2) -> float:
    best = float("inf")
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            args = [a.replace("{out}", d) for a in argv]
            t = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "animbake", *args], env=_env(backend),
                               capture_output=True, text=True, cwd=ROOT)
            dt = time.perf_counter() - t
            if r.returncode != 0:
                raise SystemExit(f"{' '.join(args)} ({backend}): {r.stderr.strip()}")
        best = min(best, dt)
    return best


def main() -> None:
    header("numpy fallback vs compiled kernels: whole commands (best of 2)")
    man = str(SAMPLES / "CesiumMan.glb")
    fox = str(SAMPLES / "Fox.glb")
    big = rig("fallback_20k", vertices=20_000, joints=60, influences=4, keys=60, duration=10.0)
    cases = [
        ("info CesiumMan", ["info", man]),
        ("bake -o Fox (key reduction)", ["bake", fox, "-a", "all", "-o", "{out}/b.glb"]),
        ("bake --vertices CesiumMan 30 fps", ["bake", man, "-a", "all", "--fps", "30",
                                              "--vertices", "{out}/v.npz", "--device", "cpu"]),
        ("bake --vertices 20k-vertex rig 30 fps", ["bake", big, "--fps", "30", "--vertices",
                                                   "{out}/v.npz", "--device", "cpu"]),
        ("retarget Fox -> Fox", ["retarget", fox, fox, "-o", "{out}/r.glb", "--replace"]),
    ]
    print(f"  {'command':<40} {'compiled':>9} {'numpy':>9} {'ratio':>7}")
    for name, argv in cases:
        c = _time(argv, "compiled")
        n = _time(argv, "numpy")
        print(f"  {name:<40} {c:8.2f}s {n:8.2f}s {n / c:6.1f}x")


if __name__ == "__main__":
    main()
