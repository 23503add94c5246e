"""Load GLSL from the shipped ``animbake.shaders`` package.

Each file must start with a ``#version`` line. The loader

* resolves ``#include "file.glsl"`` (one level of textual inclusion,
  wrapped in ``#line`` directives so compiler messages keep their lines);
* injects ``#define NAME VALUE`` lines right after ``#version``;
* on a compile or link error raises :class:`ShaderError` naming the file
  and line of the source, not of the assembled string.
"""

from __future__ import annotations

import re
from importlib import resources

import moderngl

_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')
# Mesa: "0:12(3): error: ..."  NVIDIA: "0(12) : error C1008: ..."
_LINE = re.compile(r"^\s*(\d+)[:(](\d+)[):(]")


class ShaderError(RuntimeError):
    """A shader failed to compile or link; the message names file:line."""


def read_source(name: str, root=None) -> str:
    """Text of shader file ``name`` from the installed package (or ``root``)."""
    try:
        base = resources.files("animbake.shaders") if root is None else root
        return (base / name).read_text() if root is not None else base.joinpath(name).read_text()
    except FileNotFoundError:
        raise ShaderError(f"shader file {name} is missing from the installation") from None


def assemble(name: str, defines: dict | None = None, root=None) -> tuple[str, list[str]]:
    """The full source of shader ``name`` and the file of each source string.

    Returns
    -------
    (source, files) : ``files[k]`` is the file that ``#line L k`` refers to.
    """
    text = read_source(name, root)
    lines = text.splitlines()
    if not lines or not lines[0].startswith("#version"):
        raise ShaderError(f"shaders/{name}:1: the first line must be #version")
    files = [name]
    out = [lines[0]]
    for k, v in (defines or {}).items():
        out.append(f"#define {k} {int(v) if isinstance(v, bool) else v}")
    out.append("#line 2 0")
    for i, line in enumerate(lines[1:], start=2):
        m = _INCLUDE.match(line)
        if m:
            inc = m.group(1)
            files.append(inc)
            sid = len(files) - 1
            body = read_source(inc, root).splitlines()
            out.append(f"#line 1 {sid}")
            out.extend(body)
            out.append(f"#line {i + 1} 0")
        else:
            out.append(line)
    return "\n".join(out) + "\n", files


def _explain(log: str, files: list[str], stage: str) -> str:
    first = None
    for ln in log.splitlines():
        m = _LINE.match(ln)
        if m and ("error" in ln.lower()):
            sid, line = int(m.group(1)), int(m.group(2))
            f = files[sid] if sid < len(files) else files[0]
            first = f"shaders/{f}:{line}: {ln.split('error', 1)[-1].lstrip(': ').strip()}"
            break
    return first or f"{stage} shader: {log.strip().splitlines()[-1] if log.strip() else 'failed'}"


def program(ctx: moderngl.Context, vertex: str, fragment: str | None = None,
            defines: dict | None = None, varyings: tuple = (), root=None) -> moderngl.Program:
    """Compile and link a program from shader files (``root``: another folder)."""
    vs, vfiles = assemble(vertex, defines, root)
    fs, ffiles = assemble(fragment, defines, root) if fragment else (None, [])
    try:
        return ctx.program(vertex_shader=vs, fragment_shader=fs, varyings=list(varyings))
    except moderngl.Error as e:
        log = str(e)
        stage = "fragment" if "fragment_shader" in log.lower() or "GL_FRAGMENT" in log else "vertex"
        files = ffiles if stage == "fragment" and ffiles else vfiles
        raise ShaderError(_explain(log, files, stage)) from None
