"""Every shader program animbake builds stays within the OpenGL 4.1 core
profile, the most macOS offers: ``#version`` at most 410 core, no
``#extension``, and each assembled source (includes resolved, defines
injected, as the loader hands it to the driver) compiles with Khronos'
reference compiler, glslangValidator, both as declared and as GLSL 4.10
core. glslang-tools comes from scripts/system-deps.sh (Debian's package)."""

from __future__ import annotations

import itertools
import re
import shutil
import subprocess

import pytest

from animbake.gl.shaders import assemble

#: (file, stage, defines) of the programs the renderer and the GPU deformer build
VARIANTS = [("grid.vert", "vert", {}), ("grid.frag", "frag", {})]
for sets, dqs, on in itertools.product((0, 1, 4), (None, 1), (0, 1)):
    # every feature off, or on (morph targets with normals, two UV sets, colours)
    base = {"INFLUENCE_SETS": sets, "MORPH_TARGETS": 3 * on, "MORPH_NORMALS": on,
            "HAS_NORMALS": on}
    if dqs:
        base["SKINNING_DQS"] = 1
    VARIANTS.append(("mesh.vert", "vert", dict(base, TEXCOORDS=2 * on, HAS_COLORS=on,
                                               HAS_TANGENTS=on, MORPH_TANGENTS=on)))
    if sets != 1:
        VARIANTS.append(("deform.vert", "vert", dict(base, CAPTURE_NORMALS=on)))
TEXTURES = ("HAS_BASE_TEXTURE", "HAS_MR_TEXTURE", "HAS_NORMAL_TEXTURE", "HAS_OCCLUSION_TEXTURE",
            "HAS_EMISSIVE_TEXTURE")
for tex, colors in itertools.product((0, 1, 2), (0, 1)):
    # the material texture switches: all compiled out, or (undefined) all in
    switches = {k: 0 for k in TEXTURES} if colors == 0 else {}
    VARIANTS.append(("mesh.frag", "frag", {"TEXCOORDS": tex, "HAS_COLORS": colors,
                                           "HAS_TANGENTS": colors, **switches}))

_VERSION = re.compile(r"^#version\s+(\d+)(?:\s+(\w+))?\s*$")


def _glslang(source: str, stage: str) -> subprocess.CompletedProcess:
    exe = shutil.which("glslangValidator")
    assert exe, "glslangValidator not found: run scripts/system-deps.sh (apt-get install glslang-tools)"
    return subprocess.run([exe, "--stdin", "-S", stage], input=source, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize("name,stage,defines", VARIANTS,
                         ids=[f"{n}-{i}" for i, (n, _, _) in enumerate(VARIANTS)])
def test_program_is_within_opengl_41_core(name, stage, defines):
    src, _ = assemble(name, defines)
    first, rest = src.split("\n", 1)
    m = _VERSION.match(first)
    assert m, f"{name}: first line {first!r}"
    version, profile = int(m.group(1)), m.group(2)
    assert version <= 410 and (version < 150 or profile == "core"), \
        f"{name}: #version {version} {profile}: macOS offers 4.1 core at most"
    assert "#extension" not in src, f"{name}: an #extension beyond 4.1 core"
    for label, text in (("as declared", src), ("as 4.10 core", "#version 410 core\n" + rest)):
        r = _glslang(text, stage)
        assert r.returncode == 0, f"{name} {defines} {label}:\n{r.stdout}{r.stderr}"


def test_the_checker_rejects_what_41_lacks():
    """A 4.3 feature (a compute-style SSBO) in a 410 shader fails: the check can fail."""
    bad = ("#version 410 core\nlayout(std430, binding = 0) buffer B { float x[]; };\n"
           "void main() { gl_Position = vec4(x[0]); }\n")
    assert _glslang(bad, "vert").returncode != 0
