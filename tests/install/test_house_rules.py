"""House rules checked on the source itself (with ``ast``, nothing imported):
no function over about 80 lines without a reason in its docstring, and no
import circle among animbake's modules."""

import ast
import pathlib

import animbake

ROOT = pathlib.Path(animbake.__file__).parent
#: the most lines (def to last line, docstring included) a function may have
#: without saying why in its docstring
LIMIT = 80
#: how a docstring says why a function is longer (``skin.dqs.skin``)
REASON = "long on purpose:"


def _sources():
    for p in sorted(ROOT.rglob("*.py")):
        yield p, ast.parse(p.read_text(encoding="utf-8"), str(p))


def long_functions(tree: ast.AST, limit: int = LIMIT) -> list[tuple[str, int, int]]:
    """(name, first line, lines) of every function over ``limit`` lines whose
    docstring gives no reason."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            if n > limit and REASON not in (ast.get_docstring(node) or "").lower():
                out.append((node.name, node.lineno, n))
    return out


def test_the_long_function_finder_finds_one():
    body = "\n".join(f"    x{i} = {i}" for i in range(LIMIT))
    tree = ast.parse(f"def f():\n    '''Short.'''\n{body}\n")
    assert long_functions(tree) == [("f", 1, LIMIT + 2)]
    tree = ast.parse(f"def f():\n    '''Long on purpose: one loop.'''\n{body}\n")
    assert long_functions(tree) == []


def test_no_function_over_80_lines_without_a_reason():
    found = [f"{p.relative_to(ROOT.parent)}:{line} {name} ({n} lines)"
             for p, tree in _sources() for name, line, n in long_functions(tree)]
    assert not found, ("functions over %d lines without 'Long on purpose: <why>' in "
                       "their docstring (split them into named steps):\n  %s"
                       % (LIMIT, "\n  ".join(found)))


def _module_names() -> dict[str, tuple[pathlib.Path, bool]]:
    mods = {}
    for p in ROOT.rglob("*.py"):
        parts = list(p.relative_to(ROOT.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (p, is_pkg)
    return mods


def _run_at_import(body: list):
    """The import statements a module runs when it is imported: not those in
    functions or classes, nor under ``if TYPE_CHECKING:``."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            yield from _run_at_import(node.orelse)
        elif isinstance(node, (ast.If, ast.Try, ast.With, ast.For, ast.While)):
            for field in ("body", "orelse", "finalbody"):
                yield from _run_at_import(getattr(node, field, []))
            for h in getattr(node, "handlers", []):
                yield from _run_at_import(h.body)


def import_graph() -> dict[str, set[str]]:
    """module -> the animbake modules it imports at import time.

    ``from pkg import name`` is an edge to ``pkg.name`` where that is a
    module (importing a submodule needs only the package object, not its
    finished ``__init__``), else to ``pkg``.
    """
    mods = _module_names()
    graph = {}
    for name, (path, is_pkg) in mods.items():
        pkg = name if is_pkg else name.rpartition(".")[0]
        out = set()
        for node in _run_at_import(ast.parse(path.read_text(encoding="utf-8")).body):
            if isinstance(node, ast.Import):
                out |= {a.name for a in node.names if a.name in mods}
                continue
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1]
                                + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if base.split(".")[0] != "animbake":
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if sub in mods else base)
        graph[name] = out - {name}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan), sorted."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_the_circle_finder_sees_imports_and_circles():
    g = import_graph()
    assert "animbake.io.validate" in g["animbake.io.reader"], g["animbake.io.reader"]
    assert "animbake.quaternion" in g["animbake.skeleton.transforms"]
    assert "animbake.defaults" in g["animbake.quaternion"]
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles():
    found = circles(import_graph())
    assert not found, f"import circles among animbake's modules: {found}"
