"""benchmarks/RESULTS.md from one ``make bench`` run: what each suite printed, with the
machine, the date and the peers' pinned versions. Written atomically at the end of the
run, so the file only ever holds one whole run."""

from __future__ import annotations

import datetime
import io
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


class Tee(io.TextIOBase):
    """``with Tee() as out:`` copies what is printed to ``sys.stdout`` into ``out.text()``,
    still printing it. On an exception the text so far is kept and the exception goes on."""

    def __enter__(self):
        self._real, self._buf = sys.stdout, io.StringIO()
        sys.stdout = self
        return self

    def __exit__(self, *exc):
        sys.stdout = self._real
        return False

    def write(self, s):
        self._real.write(s)
        return self._buf.write(s)

    def flush(self):
        self._real.flush()

    def text(self) -> str:
        return self._buf.getvalue()


def _run(cmd) -> str:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _peers() -> list[str]:
    """One line per peer tool: pinned version (tools/*/package.json), and whether
    it is installed here (its node_modules)."""
    out = []
    for pkg in sorted(ROOT.glob("tools/*/package.json")):
        deps = json.loads(pkg.read_text()).get("dependencies", {})
        for name, version in deps.items():
            here = (pkg.parent / "node_modules" / name / "package.json").is_file()
            out.append(f"| `{name}` | {version} | `{pkg.parent.relative_to(ROOT)}` | "
                       f"{'yes' if here else 'no (its figures are skipped)'} |")
    return out


def write_results(path, sections: dict[str, str], blas_threads: int, failed=()) -> None:
    """Write ``path`` (benchmarks/RESULTS.md) from ``sections`` (suite name -> the text it
    printed), under a temporary name then renamed."""
    import numpy as np
    import animbake
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    commit = _run(["git", "rev-parse", "--short", "HEAD"]) or "unknown"
    dirty = " (with uncommitted changes)" if _run(["git", "status", "--porcelain"]) else ""
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "-"
    lines = [
        "# Benchmark results",
        "",
        "Written by `make bench` (`benchmarks/run.py`) from its latest run only; every run",
        "replaces this file. Figures are measured, never asserted. Each section is what the",
        "suite printed, with the peers' figures side by side where the suite has a peer.",
        "Wall times on a machine whose load average is above its CPU count are noisy; the",
        "CPU times, where a suite prints them, are the figures to compare.",
        "",
        f"- date: {now}",
        f"- animbake {animbake.__version__}, commit {commit}{dirty}",
        f"- machine: {os.cpu_count()} CPUs, `{platform.platform()}`, {platform.machine()}"
        f"{', ' + platform.processor() if platform.processor() else ''}",
        f"- load average at the end (1 / 5 / 15 min): {load}",
        f"- python {platform.python_version()}, numpy {np.__version__}, BLAS threads "
        f"{blas_threads}, node {_run(['node', '--version']) or 'not found'}",
        f"- suites in this run: {', '.join(sections) or 'none'}"
        f"{'; failed: ' + ', '.join(failed) if failed else ''}",
        "",
        "| peer | pinned version | where | installed |",
        "|---|---|---|---|",
        *_peers(),
        "",
    ]
    for name, text in sections.items():
        lines += [f"## {name}", "", "```text", text.strip("\n"), "```", ""]
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines))
    os.replace(tmp, path)
