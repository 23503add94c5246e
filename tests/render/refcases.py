"""The reference-image cases, shared by the test and tests/render/make_references.py."""

from pathlib import Path

HERE = Path(__file__).resolve().parent
REF = HERE / "reference"
SAMPLES = HERE.parent.parent / "samples"

#: name -> (sample, animation, time, extra options)
CASES = {
    "skinned_cesiumman": ("CesiumMan.glb", "all", 0.6, {}),
    "skinned_fox_grid": ("Fox.glb", "Walk", 0.3, {"grid": True}),
    "morphed_stress": ("MorphStressTest.gltf", "Pulse", 1.2, {}),
    "rigid_cs_rotate": ("blender-io/01_cs_rotate/01_cs_rotate.gltf", "0", 0.7, {}),
}
SIZE = 160


def render_case(name):
    import numpy as np

    from animbake.evaluate import Evaluation
    from animbake.io import load
    from animbake.rendering.renderer import Renderer, RenderOptions
    sample, anim, t, extra = CASES[name]
    m = load(str(SAMPLES / sample))
    ev = Evaluation.create(m, anim, np.array([t]))
    r = Renderer(m, ev, RenderOptions(width=SIZE, height=SIZE, **extra))
    try:
        return r.render(0)
    finally:
        r.release()
