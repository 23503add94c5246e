"""Batch job lists: the jobs file (text, JSON, YAML) and ``--each`` templates.

Input -> output example::

    jobs.txt:  render models/fox.glb -o out/fox_####.png --fps 24
               bake models/man.glb --vertices out/man.npz
    -> [Job("render", ["models/fox.glb", "-o", "out/fox_####.png", "--fps", "24"],
            "jobs.txt:1"),
        Job("bake", ["models/man.glb", "--vertices", "out/man.npz"], "jobs.txt:2")]
"""

from __future__ import annotations

import glob
import json
import os
import re
import shlex
from dataclasses import dataclass

from ..errors import AnimbakeError, UsageError


@dataclass(frozen=True)
class Job:
    """One animbake command line of the batch.

    Attributes
    ----------
    command : str
        The subcommand (``render``, ``bake``, ...).
    args : tuple[str, ...]
        Its arguments, as a shell would pass them.
    where : str
        Where the job came from (``jobs.txt:3``, ``--each models/a.glb``), for messages.
    """

    command: str
    args: tuple
    where: str

    def argv(self) -> list[str]:
        return [self.command, *self.args]


def read_jobs(path: str) -> list[Job]:
    """Read a jobs file: ``.json``, ``.yaml``/``.yml``, else one command line per line.

    Text lines are split as a POSIX shell would (quotes, backslashes); blank
    lines and lines starting with ``#`` are skipped; a leading ``animbake``
    is dropped. JSON and YAML give a list of ``{command: str, args: [str] | str}``.
    """
    name = os.path.basename(path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise AnimbakeError(f"{path}: cannot read the jobs file ({e.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise AnimbakeError(f"{name}: not UTF-8 text (byte {e.start})") from None
    ext = os.path.splitext(path)[1].lower()
    if ext == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise AnimbakeError(f"{name}:{e.lineno}: not valid JSON ({e.msg})") from None
        return _from_list(data, name)
    if ext in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise AnimbakeError("YAML job files need PyYAML: pip install 'animbake[dask]' "
                                "(or PyYAML), or use a .json or text jobs file") from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            at = f":{mark.line + 1}" if mark is not None else ""
            raise AnimbakeError(f"{name}{at}: not valid YAML "
                                f"({getattr(e, 'problem', None) or e})") from None
        return _from_list(data, name)
    jobs = []
    for i, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        try:
            words = shlex.split(s)
        except ValueError as e:
            raise AnimbakeError(f"{name}:{i}: cannot split the line ({e})") from None
        jobs.append(_job(words, f"{name}:{i}"))
    if not jobs:
        raise AnimbakeError(f"{name}: no jobs in the file")
    return jobs


def _from_list(data, name: str) -> list[Job]:
    if not isinstance(data, list) or not data:
        raise AnimbakeError(f"{name}: expected a non-empty list of {{command, args}}")
    jobs = []
    for i, item in enumerate(data, 1):
        where = f"{name}: job {i}"
        if not isinstance(item, dict) or not isinstance(item.get("command"), str):
            raise AnimbakeError(f"{where}: expected {{command: str, args: [str]}}")
        extra = set(item) - {"command", "args"}
        if extra:
            raise AnimbakeError(f"{where}: unknown key(s) {', '.join(sorted(map(str, extra)))}")
        args = item.get("args", [])
        if isinstance(args, str):
            try:
                args = shlex.split(args)
            except ValueError as e:
                raise AnimbakeError(f"{where}: cannot split args ({e})") from None
        if not isinstance(args, list) or not all(
                isinstance(a, (str, int, float)) and not isinstance(a, bool) for a in args):
            raise AnimbakeError(f"{where}: args must be a list of strings")
        jobs.append(_job([item["command"], *map(str, args)], where))
    return jobs


def _job(words: list[str], where: str) -> Job:
    if words and words[0] == "animbake":
        words = words[1:]
    if not words:
        raise AnimbakeError(f"{where}: no command")
    if words[0] == "batch":
        raise AnimbakeError(f"{where}: a batch cannot run another batch")
    return Job(words[0], tuple(words[1:]), where)


PLACEHOLDERS = ("model", "stem", "dir", "anim", "anim_index")
_FIELD = re.compile(r"\{(\w+)\}")
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def anim_label(name: str, index: int) -> str:
    """``{anim}``: the animation's name made safe for file names, or its index."""
    s = _UNSAFE.sub("_", name).strip("._")
    return s or str(index)


def expand_template(pattern: str, template: tuple[str, ...], each_animation: bool,
                    animations) -> list[Job]:
    """One job per file matching ``pattern`` (``**`` recurses), per animation with
    ``each_animation``.

    Parameters
    ----------
    pattern : str
        A glob, e.g. ``models/**/*.glb``; matches are sorted.
    template : tuple[str, ...]
        ``COMMAND ARGS...`` with ``{model}`` (the matched path), ``{stem}``
        (its name without extension), ``{dir}`` (its folder), ``{anim}`` (the
        animation's name, file-name safe) and ``{anim_index}``.
    animations : callable
        ``animations(path) -> list[str]``: the names of a file's animations.
    """
    if not template:
        raise UsageError("--each: give the command to run after --, e.g. "
                         "--each 'models/*.glb' -- render {model} -o out/{stem}_####.png")
    for w in template:
        for f in _FIELD.findall(w):
            if f not in PLACEHOLDERS:
                raise UsageError(f"--each: unknown placeholder {{{f}}} in {w!r} "
                                 f"(use {', '.join('{' + p + '}' for p in PLACEHOLDERS)})")
    uses_anim = any("{anim" in w for w in template)
    if uses_anim and not each_animation:
        raise UsageError("{anim} needs --each-animation")
    if each_animation and not uses_anim:
        raise UsageError("--each-animation: use {anim} or {anim_index} in the output names, "
                         "or every animation writes the same files")
    files = sorted(p for p in glob.glob(pattern, recursive=True) if os.path.isfile(p))
    if not files:
        raise UsageError(f"--each {pattern!r}: no file matches")
    has_anim_opt = any(w in ("-a", "--animation") or w.startswith("--animation=")
                       for w in template[1:])
    jobs = []
    for path in files:
        stem = os.path.splitext(os.path.basename(path))[0]
        base = {"model": path, "stem": stem, "dir": os.path.dirname(path) or "."}
        if not each_animation:
            jobs.append(_job(_fill(template, base), f"--each {path}"))
            continue
        for i, name in enumerate(animations(path)):
            v = dict(base, anim=anim_label(name, i), anim_index=str(i))
            words = _fill(template, v)
            if not has_anim_opt:
                words += ["--animation", str(i)]
            jobs.append(_job(words, f"--each {path} animation {i}"))
    return jobs


def _fill(template, values: dict) -> list[str]:
    return [_FIELD.sub(lambda m: values[m.group(1)], w) for w in template]
