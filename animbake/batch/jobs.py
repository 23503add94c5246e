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
import os
import re
from dataclasses import dataclass

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..fsutil import read_side_file
from ..sidefiles import check_text, decode, parse_json, parse_yaml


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
    after : tuple[int, ...]
        Indices of the jobs that must finish before this one starts.
    """

    command: str
    args: tuple
    where: str
    after: tuple = ()

    def argv(self) -> list[str]:
        return [self.command, *self.args]


def read_jobs(path: str) -> list[Job]:
    """Read a jobs file: ``.json``, ``.yaml``/``.yml``, else one command line per line.

    Text lines are split as a POSIX shell would (quotes, backslashes), in
    linear time; only ``\n`` ends a line (``\r``, U+2028 and the other
    Unicode line breaks are characters of the line). Blank lines and lines
    starting with ``#`` are skipped; a leading ``animbake`` is dropped. JSON
    and YAML give a list of ``{command: str, args: [str] | str, after: N |
    [N]}`` (``after``: the 1-based jobs that must finish first, for a job
    that reads what another writes).

    The file must be a regular file of at most
    :data:`animbake.defaults.MAX_JOBS_FILE_BYTES`; a line is at most
    :data:`animbake.defaults.MAX_JOB_LINE_CHARS` characters; JSON and YAML
    follow the side-file rules (:mod:`animbake.sidefiles`).
    """
    name = os.path.basename(path)
    raw = read_side_file(path, f"{path} (the jobs file)", defaults.MAX_JOBS_FILE_BYTES)
    text = decode(raw, name)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".json":
        return _from_list(parse_json(text, name), name)
    if ext in (".yaml", ".yml"):
        return _from_list(parse_yaml(text, name), name)
    jobs = []
    for i, line in enumerate(text.split("\n"), 1):
        s = line.strip(" \t\r")
        if not s or s.startswith("#"):
            continue
        where = f"{name}:{i}"
        words = split_line(s, where)
        jobs.append(_job(words, where))
    if not jobs:
        raise AnimbakeError(f"{name}: no jobs in the file")
    return jobs


# one token of a POSIX shell word: 'quoted', "quoted" (\\ \" escaped), \x, or a plain run
_TOKEN = re.compile(r"""'([^']*)'|"((?:[^"\\]|\\.)*)"|\\(.)|([^ \t\r\n'"\\]+)|([ \t\r\n]+)""",
                    re.S)
_DQ_ESCAPE = re.compile(r'\\([\\"$`\n])')


def split_line(line: str, where: str) -> list[str]:
    """Split ``line`` into words as ``shlex.split`` (POSIX mode) does, in linear time.

    Raises :class:`UsageError` (exit 2) for a line longer than
    :data:`animbake.defaults.MAX_JOB_LINE_CHARS`, an unclosed quote, a
    trailing backslash, a NUL or a lone surrogate.
    """
    if len(line) > defaults.MAX_JOB_LINE_CHARS:
        raise UsageError(f"{where}: the line is {len(line)} characters long (at most "
                         f"{defaults.MAX_JOB_LINE_CHARS})")
    try:
        check_text(line, where)
    except AnimbakeError as e:
        raise UsageError(str(e)) from None
    words: list[str] = []
    cur: list[str] | None = None
    pos = 0
    n = len(line)
    while pos < n:
        m = _TOKEN.match(line, pos)
        if m is None:
            c = line[pos]
            why = "no closing quotation" if c in "'\"" else "no escaped character"
            raise UsageError(f"{where}: cannot split the line ({why} at column {pos + 1})")
        pos = m.end()
        sq, dq, esc, plain, space = m.groups()
        if space is not None:
            if cur is not None:
                words.append("".join(cur))
                cur = None
            continue
        if cur is None:
            cur = []
        if sq is not None:
            cur.append(sq)
        elif dq is not None:
            cur.append(_DQ_ESCAPE.sub(r"\1", dq))
        elif esc is not None:
            cur.append(esc)
        else:
            cur.append(plain)
    if cur is not None:
        words.append("".join(cur))
    return words


def _from_list(data, name: str) -> list[Job]:
    if not isinstance(data, list) or not data:
        raise AnimbakeError(f"{name}: expected a non-empty list of {{command, args}}")
    jobs = []
    for i, item in enumerate(data, 1):
        where = f"{name}: job {i}"
        if not isinstance(item, dict) or not isinstance(item.get("command"), str):
            raise AnimbakeError(f"{where}: expected {{command: str, args: [str]}}")
        extra = set(item) - {"command", "args", "after"}
        if extra:
            raise AnimbakeError(f"{where}: unknown key(s) {', '.join(sorted(map(str, extra)))}")
        args = item.get("args", [])
        if isinstance(args, str):
            args = split_line(args, f"{where}: args")
        if not isinstance(args, list) or not all(
                isinstance(a, (str, int, float)) and not isinstance(a, bool) for a in args):
            raise AnimbakeError(f"{where}: args must be a list of strings")
        args = [str(a) for a in args]
        for a in [item["command"], *args]:
            try:
                check_text(a, where)
            except AnimbakeError as e:
                raise UsageError(str(e)) from None
        after = item.get("after", [])
        after = [after] if isinstance(after, int) and not isinstance(after, bool) else after
        if not isinstance(after, list) or not all(
                isinstance(a, int) and not isinstance(a, bool) and 1 <= a <= len(data)
                and a != i for a in after):
            raise AnimbakeError(f"{where}: after must be the number of another job "
                                f"(1..{len(data)}) or a list of them")
        jobs.append(_job([item["command"], *args], where, tuple(a - 1 for a in after)))
    for i, j in enumerate(jobs):
        _check_after(jobs, i, name)
    return jobs


def _check_after(jobs: list[Job], start: int, name: str) -> None:
    """Refuse a cycle of ``after`` references through job ``start``."""
    seen, stack = set(), list(jobs[start].after)
    while stack:
        k = stack.pop()
        if k == start:
            raise AnimbakeError(f"{name}: job {start + 1}: its after jobs wait for it "
                                "(a cycle)")
        if k not in seen:
            seen.add(k)
            stack.extend(jobs[k].after)


def _job(words: list[str], where: str, after: tuple = ()) -> Job:
    if words and words[0] == "animbake":
        words = words[1:]
    if not words:
        raise UsageError(f"{where}: no command")
    if words[0] == "batch":
        raise UsageError(f"{where}: a batch cannot run another batch")
    return Job(words[0], tuple(words[1:]), where, tuple(after))


def take_batch_options(template: tuple[str, ...], command_options: set[str],
                       batch_options: dict[str, bool]) -> tuple[tuple[str, ...], dict]:
    """Split ``batch``'s own options off the end part of ``--each GLOB -- COMMAND ARGS...``.

    ``batch --each 'm/*.glb' -- render {model} -o out/{stem}.gif --workers 2``
    means ``--workers`` for batch: an option of ``batch_options`` (name ->
    takes a value) that the command itself does not have (``command_options``)
    is taken out of the template, in either ``--opt V`` or ``--opt=V`` form.

    Returns (the template without them, {option name: value or True}).
    """
    out, taken, i = [], {}, 0
    words = list(template)
    while i < len(words):
        w = words[i]
        name, eq, val = w.partition("=")
        if i > 0 and name in batch_options and name not in command_options:
            if batch_options[name]:
                if not eq:
                    if i + 1 >= len(words):
                        raise UsageError(f"{name}: needs a value")
                    val = words[i + 1]
                    i += 1
                taken[name] = val
            elif eq:
                raise UsageError(f"{name}: takes no value")
            else:
                taken[name] = True
            i += 1
            continue
        out.append(w)
        i += 1
    return tuple(out), taken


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
