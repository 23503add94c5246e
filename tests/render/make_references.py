"""Regenerate the reference PNGs: python tests/render/make_references.py

Run it only after checking by eye that a rendering change is intended.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from PIL import Image  # noqa: E402

from refcases import CASES, REF, render_case  # noqa: E402

REF.mkdir(exist_ok=True)
for name in CASES:
    Image.fromarray(render_case(name)).save(REF / f"{name}.png")
    print("wrote", REF / f"{name}.png")
