"""The shader loader: #version check, defines, includes, file:line errors."""

import pytest

from animbake.gl import shaders


def test_every_shipped_shader_starts_with_version():
    for name in ("deform.vert", "mesh.vert", "mesh.frag", "grid.vert", "grid.frag",
                 "skinning.glsl"):
        src = shaders.read_source(name)
        if name.endswith((".vert", ".frag")):
            assert src.startswith("#version 330 core"), name


def test_defines_are_injected_after_version():
    src, files = shaders.assemble("deform.vert", {"INFLUENCE_SETS": 2, "MORPH_TARGETS": 3})
    lines = src.splitlines()
    assert lines[0].startswith("#version")
    assert lines[1] == "#define INFLUENCE_SETS 2" and lines[2] == "#define MORPH_TARGETS 3"
    assert files == ["deform.vert", "skinning.glsl", "dqs.glsl"]  # dqs.glsl
    assert "#include" not in src and "void deform(" in src


@pytest.fixture
def shader_dir(tmp_path):
    (tmp_path / "inc.glsl").write_text("float f() {\n  return 1.0\n}\n")
    (tmp_path / "bad_inc.vert").write_text(
        '#version 330 core\n#include "inc.glsl"\nvoid main() { gl_Position = vec4(f()); }\n')
    (tmp_path / "bad.vert").write_text(
        "#version 330 core\nvoid main() {\n  gl_Position = vec4(undefined_thing);\n}\n")
    (tmp_path / "nover.vert").write_text("void main() {}\n")
    (tmp_path / "ok.vert").write_text(
        "#version 330 core\nvoid main() { gl_Position = vec4(float(VALUE)); }\n")
    return tmp_path


def test_compile_error_names_file_and_line(shader_dir, gl):
    with pytest.raises(shaders.ShaderError, match=r"^shaders/bad\.vert:3: .*undefined_thing"):
        shaders.program(gl, "bad.vert", None, {"X": 1}, root=shader_dir)


def test_error_in_an_include_names_the_include(shader_dir, gl):
    with pytest.raises(shaders.ShaderError, match=r"^shaders/inc\.glsl:3: "):
        shaders.program(gl, "bad_inc.vert", None, {}, root=shader_dir)


def test_missing_version_is_refused(shader_dir, gl):
    with pytest.raises(shaders.ShaderError, match="must be #version"):
        shaders.program(gl, "nover.vert", None, {}, root=shader_dir)


def test_define_reaches_the_shader(shader_dir, gl):
    with pytest.raises(shaders.ShaderError):
        shaders.program(gl, "ok.vert", None, {}, root=shader_dir)  # VALUE undefined
    shaders.program(gl, "ok.vert", None, {"VALUE": 2}, root=shader_dir)


def test_missing_file(gl):
    with pytest.raises(shaders.ShaderError, match="missing"):
        shaders.read_source("nope.vert")
