"""The layout's rules, checked on the source: no import cycles (counting imports inside
functions), no private name used outside the module that defines it, no module over
:data:`MAX_LINES` lines, and the library never imports ``calib_synth`` or the command line.

The import graph is read from the source with :mod:`ast`, not by importing: every
``import`` and ``from ... import`` statement, wherever it is, is an edge. Importing a
submodule also imports its parent package; those implicit edges are not counted (a package's
``__init__`` importing its own modules is how a package re-exports its API), the explicit
ones are.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("calib", "calib_synth")
MAX_LINES = 800
#: the longest function body in calib/, docstring excluded: a longer one does more than one thing
MAX_FUNCTION_LINES = 80
#: modules that may import calib_synth (lazily: the commands that render synthetic data)
SYNTH_USERS = {"calib.cli.render", "calib.cli.demo"}


def module_files() -> dict:
    """Dotted module name -> path of every module of calib and calib_synth (``samples/`` is ``calib.samples``)."""
    out = {}
    for top in PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    for path in sorted((ROOT / "samples").glob("*.py")):
        name = path.stem
        out["calib.samples" + ("" if name == "__init__" else "." + name)] = path
    return out


MODULES = module_files()


def is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute module that ``from ... import`` in ``module`` reads from."""
    if node.level == 0:
        return node.module
    base = module.split(".") if is_package(module) else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(module: str) -> list:
    """(imported module, names or None, line) of every import statement in ``module``, at any depth."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out.append((resolve(module, node), [a.name for a in node.names], node.lineno))
    return out


def edges() -> dict:
    """Module -> set of the project modules it imports explicitly."""
    graph = {m: set() for m in MODULES}
    for m in MODULES:
        for target, names, _ in imports(m):
            for name in names or [None]:
                sub = f"{target}.{name}" if name else None
                if sub in MODULES:  # from package import submodule
                    graph[m].add(sub)
                elif target in MODULES:
                    graph[m].add(target)
                elif names is None:  # import a.b.c: the deepest project module named
                    parts = target.split(".")
                    while parts and ".".join(parts) not in MODULES:
                        parts.pop()
                    if parts:
                        graph[m].add(".".join(parts))
        graph[m].discard(m)
    return graph


def cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_cycles():
    found = cycles(edges())
    assert found == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def package_of(module: str) -> str:
    return module if is_package(module) else module.rsplit(".", 1)[0]


def private_uses(path: Path, module: str | None) -> list:
    """Private names of project modules that the file at ``path`` (module ``module``, or None for a
    test file) imports or reads as attributes, with their line numbers."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bad, aliases = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = resolve(module, node) if module else node.module
            if target is None or target.split(".")[0] not in PACKAGES:
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in MODULES:
                    aliases[a.asname or a.name] = sub
                    # a package-private module (_x.py) is for its own package, and for tests
                    if private(a.name) and module and not (module == target or module.startswith(target + ".")):
                        bad.append((node.lineno, sub))
                elif private(a.name):
                    bad.append((node.lineno, sub))
                # a private module in the path: from calib.cli._output import X
            tail = [p for p in target.split(".") if private(p)]
            if tail and module and not module.startswith(target.rsplit(".", 1)[0] + "."):
                bad.append((node.lineno, target))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in PACKAGES and a.asname:
                    aliases[a.asname] = a.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and private(node.attr) and isinstance(node.value, ast.Name):
            if node.value.id in aliases:
                bad.append((node.lineno, f"{aliases[node.value.id]}.{node.attr}"))
    return bad


def test_no_private_name_is_used_outside_its_module():
    bad = []
    for module, path in MODULES.items():
        bad += [f"{path.relative_to(ROOT)}:{line}: {name}" for line, name in private_uses(path, module)]
    for path in sorted((ROOT / "tests").rglob("*.py")):
        bad += [f"{path.relative_to(ROOT)}:{line}: {name}" for line, name in private_uses(path, None)]
    assert bad == [], "private names used outside their module:\n" + "\n".join(bad)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_is_longer_than_the_limit(module):
    lines = len(MODULES[module].read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{MODULES[module].relative_to(ROOT)} has {lines} lines (limit {MAX_LINES})"


def function_lengths(path: Path) -> list:
    """(body lines without the docstring, line, name) of every function and method in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            first = body[0]
            docstring = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            if docstring and isinstance(first.value.value, str):
                if len(body) == 1:
                    continue
                first = body[1]
            start = min([first.lineno] + [d.lineno for d in getattr(first, "decorator_list", [])])
            out.append((node.end_lineno - start + 1, node.lineno, node.name))
    return out


def test_no_function_in_the_library_is_longer_than_the_limit():
    bad = [f"{path.relative_to(ROOT)}:{line}: {name} has {n} lines"
           for module, path in MODULES.items() if module.startswith("calib.")
           for n, line, name in function_lengths(path) if n > MAX_FUNCTION_LINES]
    assert bad == [], f"functions over {MAX_FUNCTION_LINES} lines (docstring excluded):\n" + "\n".join(bad)


def test_the_function_length_counts_the_body_without_the_docstring(tmp_path):
    source = tmp_path / "m.py"
    source.write_text('def f():\n    """Doc\n    string."""\n    a = 1\n    return a\n\n\ndef g():\n    return 2\n')
    assert sorted(function_lengths(source)) == [(1, 8, "g"), (2, 1, "f")]


def test_the_library_imports_neither_synth_nor_the_command_line():
    graph = edges()
    bad = []
    for m, targets in graph.items():
        if not m.startswith("calib.") or m.startswith("calib.samples"):
            continue
        for t in targets:
            if t.split(".")[0] == "calib_synth" and m not in SYNTH_USERS:
                bad.append(f"{m} imports {t}")
            if t.startswith("calib.cli") and not m.startswith("calib.cli"):
                bad.append(f"{m} imports {t}")
    assert bad == [], "\n".join(bad)


def test_every_subpackage_reexports_an_api():
    for pkg in ("camera", "extrinsics", "intrinsics", "targets", "handeye", "slit", "io", "cli"):
        init = ROOT / "calib" / pkg / "__init__.py"
        tree = ast.parse(init.read_text(encoding="utf-8"))
        names = [n for n in tree.body if isinstance(n, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in t_targets(n))]
        assert names, f"calib/{pkg}/__init__.py has no __all__"
        assert ast.get_docstring(tree), f"calib/{pkg}/__init__.py has no docstring"


def t_targets(node: ast.Assign) -> list:
    return node.targets


def test_every_package_is_in_the_wheel():
    """pyproject lists its packages explicitly: a new subpackage missing there would be left out of
    an installed calib (tests run on the checkout would not notice; the command line would fail).
    The list is read as a Python literal: tomllib is not in Python 3.10."""
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    section = text[text.index("\n[tool.setuptools]\n"):]
    listed = set(ast.literal_eval(re.search(r"^packages = (\[.*?\])", section, re.M | re.S).group(1)))
    assert {"calib", "calib.cli", "calib_synth.studies"} <= listed
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("calib", "calib_synth")
             for p in (ROOT / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert found - listed == set()
