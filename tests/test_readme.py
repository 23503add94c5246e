"""Every usage line of the README runs as typed.

The README's shell blocks hold one example per command, written against the bundled
``samples/`` and writing into ``out/``. Each line starting with ``animbake`` runs here as a
whole process, in README order, in one scratch folder where ``samples`` is the repository's
samples folder (so ``out/`` lands in the scratch folder), as a user pasting them one after
another would run them: later lines may read what earlier ones wrote (``curves --baked``).
Each must exit 0 with no ``error:`` line, and write the outputs it names. The README's Python
block runs too, in a fresh folder.
"""

from __future__ import annotations

import fnmatch
import glob
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import ROOT, SAMPLES

README = ROOT / "README.md"

_BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)

#: options whose value is a file or folder the command writes
_OUTPUTS = {"-o", "--output", "--vertices", "--poses", "--vat", "--contact-sheet",
            "--save-camera"}


def _blocks(lang: str) -> list[str]:
    return [body for kind, body in _BLOCK.findall(README.read_text()) if kind == lang]


def usage_lines() -> list[str]:
    """The ``animbake ...`` lines of the README's sh blocks, continuations joined."""
    out = []
    for body in _blocks("sh"):
        for line in body.replace("\\\n", " ").splitlines():
            if line.strip().startswith("animbake "):
                out.append(line.strip())
    return out


LINES = usage_lines()


def _argv(line: str) -> list[str]:
    # as sh reads it: '#' starts a comment only at the start of a word (run_####.png is a name)
    argv = shlex.split(re.sub(r"(^|\s)#.*$", "", line))
    assert argv[0] == "animbake", line
    return argv[1:]


def _named_outputs(argv: list[str]) -> list[str]:
    """The outputs a (non-batch) line names; batch templates are checked by their files."""
    if argv[0] == "batch":
        return []
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in _OUTPUTS]


def _env() -> dict:
    env = dict(os.environ)
    # this checkout's animbake, whatever is installed
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.pop("ANIMBAKE_DEBUG", None)
    return env


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("readme")
    (d / "samples").symlink_to(SAMPLES, target_is_directory=True)
    return d


def test_readme_has_one_example_per_command():
    firsts = [_argv(ln) for ln in LINES]
    have = {a[0] for a in firsts}
    for cmd in ("info", "render", "bake", "curves", "retarget", "attach", "batch"):
        assert cmd in have, f"the README has no `animbake {cmd}` usage line"
    bake_outputs = {o for a in firsts if a[0] == "bake" for o in a
                    if o in ("-o", "--vertices", "--poses", "--vat")}
    assert bake_outputs == {"-o", "--vertices", "--poses", "--vat"}, \
        f"README bake examples cover {sorted(bake_outputs)}"
    each_anim = [ln for ln in LINES if "--each-animation" in ln]
    assert each_anim and all("{anim" in ln for ln in each_anim), \
        f"--each-animation examples must put {{anim}} in their output names: {each_anim}"


def _files(d: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in (d / "out").rglob("*") if p.is_file()} \
        if (d / "out").is_dir() else {}


@pytest.mark.parametrize("line", LINES, ids=[re.sub(r"[^\w.%/-]+", "_", ln[9:]) for ln in LINES])
def test_readme_usage_line(line, workdir):
    argv = _argv(line)
    before = _files(workdir)
    p = subprocess.run([sys.executable, "-m", "animbake", *argv], cwd=workdir, env=_env(),
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"`{line}` exited {p.returncode}:\n{p.stderr}"
    assert "Traceback" not in p.stderr and not re.search(r"^error:", p.stderr, re.M), \
        f"`{line}`:\n{p.stderr}"
    for out in _named_outputs(argv):
        if "#" in out or "%" in out:
            pattern = re.sub(r"#+|%0?\d*d", "*", out)
            assert glob.glob(str(workdir / pattern)), f"`{line}` wrote nothing like {out}"
        else:
            assert (workdir / out).exists(), f"`{line}` did not write {out}"
    if argv[0] == "batch" and "--each" in argv:
        # every file the template names (one per model, or per animation) was written
        template = argv[argv.index("--") + 1:]
        target = template[template.index("-o") + 1]
        pattern = str(workdir / re.sub(r"\{[a-z_]+\}", "*", target))
        written = [f for f, t in _files(workdir).items()
                   if before.get(f) != t and fnmatch.fnmatch(f, pattern)]
        models = glob.glob(str(workdir / argv[argv.index("--each") + 1]))
        assert len(written) >= len(models) > 0, f"`{line}` wrote {written} for {models}"


def test_readme_python_block(tmp_path):
    (tmp_path / "samples").symlink_to(SAMPLES, target_is_directory=True)
    blocks = _blocks("python")
    assert blocks, "the README has no Python example"
    for code in blocks:
        p = subprocess.run([sys.executable, "-c", code],
                           cwd=tmp_path, env=_env(), capture_output=True, text=True,
                           timeout=600)
        assert p.returncode == 0, f"the README's Python block failed:\n{p.stderr}"
        assert p.stdout.split()[-1:] == ["True"], f"the block's last line prints True: {p.stdout!r}"
    assert (tmp_path / "out" / "walk.gif").is_file()
    assert (tmp_path / "out" / "fox_baked.glb").is_file()


def docs_usage_lines() -> list[tuple[str, str]]:
    """(page, line) for the ``animbake ...`` lines of docs/*.md's sh blocks."""
    out = []
    for page in sorted((ROOT / "docs").glob("*.md")):
        for kind, body in _BLOCK.findall(page.read_text()):
            if kind == "sh":
                out += [(page.name, ln.strip()) for ln in body.replace("\\\n", " ").splitlines()
                        if ln.strip().startswith("animbake ")]
    return out


def test_docs_usage_lines_parse():
    """The docs pages' examples name real commands and options with valid values: each
    line is parsed by the command's own click parser (running them all is the README's
    test's job; these would double its time)."""
    import click

    from animbake.cli import cli
    lines = docs_usage_lines()
    assert len(lines) >= 10, lines
    bad = []

    def parse(page, line, argv):
        with click.Context(cli) as ctx:
            cmd = cli.get_command(ctx, argv[0])
            if cmd is None:
                bad.append(f"{page}: `{line}`: no command {argv[0]!r}")
                return
            try:
                cmd.make_context(argv[0], argv[1:], parent=ctx)
            except click.ClickException as e:
                bad.append(f"{page}: `{line}`: {e.format_message()}")

    for page, line in lines:
        argv = _argv(line)
        parse(page, line, argv)
        if argv[0] == "batch" and "--" in argv:  # the job template, with its fields filled
            job = [re.sub(r"\{[a-z_]+\}", "x", a) for a in argv[argv.index("--") + 1:]]
            parse(page, line, job)
    assert not bad, "\n".join(bad)
