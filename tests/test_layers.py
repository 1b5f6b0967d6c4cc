"""Imports run one way: the analysis modules never import the stages that drive them.

Read from the source (``ast``), so that an import inside a function -- the usual way a
circle is hidden -- counts as much as one at the top of a module, and relative imports
(``from ..pipeline import x``, ``from .. import pipeline``) as much as absolute ones.
"""

import ast
from pathlib import Path

import pytest

import mesoloop

SRC = Path(mesoloop.__file__).parent

#: The stages that drive the analysis (and the entry points): nothing below imports them.
UPPER = {"pipeline", "series", "report", "cli", "ensemble"}
#: ``python -m mesoloop``: the command line itself.
ENTRY = {"__main__"}
#: The analysis modules named in the design; every other top-level module (the exporter,
#: the run directory, the helpers) is held to the same rule, and a new ``rigidity``,
#: ``chains`` or ``transitions`` module is covered the day it is added.
NAMED = {"dem", "network", "image", "stats", "indexes", "fabric"}


def _top(path, root=SRC):
    """The top-level name (``network`` for ``network/readers.py``) of a source file."""
    rel = path.relative_to(root).with_suffix("")
    return rel.parts[0]


def _held_modules():
    tops = {p.stem for p in SRC.glob("*.py")} | {p.name for p in SRC.iterdir()
                                                 if (p / "__init__.py").is_file()}
    return sorted(tops - UPPER - ENTRY - {"__init__"})


def _package(path, root=SRC):
    """The dotted package a source file's relative imports start from."""
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    return parts[:-1]  # a package's __init__ and its modules start from the package


def imported(path, root=SRC):
    """``(line, dotted name)`` of every mesoloop module a source file imports, anywhere
    in it; ``from X import name`` gives both ``X`` and ``X.name`` (a name may be a
    submodule), ``importlib.import_module("...")`` with a constant name counts too."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = _package(path, root)
                base = base[:len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append((node.lineno, module))
            out += [(node.lineno, f"{module}.{a.name}") for a in node.names]
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr",
                                                     getattr(node.func, "id", None))
              == "import_module" and node.args and isinstance(node.args[0], ast.Constant)):
            out.append((node.lineno, str(node.args[0].value)))
    return [(line, name) for line, name in out if name.split(".")[0] == "mesoloop"]


def violations(root=SRC):
    """``file:line imports mesoloop.X`` for every import of an upper stage below it."""
    bad = []
    for path in sorted(root.rglob("*.py")):
        if _top(path, root) in UPPER | ENTRY:
            continue  # the package's own __init__ is checked: every import runs it
        for line, name in imported(path, root):
            parts = name.split(".")
            if len(parts) > 1 and parts[1] in UPPER:
                bad.append(f"{path.relative_to(root.parent)}:{line} imports {name}")
    return sorted(set(bad))


def test_the_analysis_modules_are_all_held_to_the_rule():
    held = _held_modules()
    assert NAMED <= set(held), f"named analysis modules missing: {NAMED - set(held)}"
    # the rule is a pattern, not a list: every module but the stages is held to it
    assert {"export", "rundir"} <= set(held) and not set(held) & (UPPER | ENTRY)


def test_no_analysis_module_imports_a_stage():
    bad = violations()
    assert not bad, "imports that run upwards:\n" + "\n".join(bad)


def test_the_scanner_sees_every_spelling(tmp_path):
    """The forms of import the rule must catch, planted in a copy of the layout."""
    pkg = tmp_path / "mesoloop"
    (pkg / "network").mkdir(parents=True)
    for name in ("__init__.py", "pipeline.py", "network/__init__.py"):
        (pkg / name).write_text("")
    forms = {
        "a.py": "from ..pipeline import run_study\n",
        "b.py": "from .. import pipeline\n",
        "c.py": "def f():\n    import mesoloop.report.html\n",
        "d.py": "def f():\n    from mesoloop.cli import main\n",
        "e.py": "import importlib\nimportlib.import_module('mesoloop.series')\n",
        "f.py": "from mesoloop import ensemble\n",
        "ok.py": "from . import core\nfrom ..rundir import SNAPSHOTS_DIR\nimport numpy\n",
    }
    for name, text in forms.items():
        (pkg / "network" / name).write_text(text)
    found = {line.split(":")[0].rsplit("/", 1)[1] for line in violations(pkg)}
    assert found == set(forms) - {"ok.py"}


def _is_module(name):
    return (SRC / f"{name}.py").is_file() or (SRC / name / "__init__.py").is_file()


def _graph():
    """Top-level module -> the top-level modules it imports (anywhere in it)."""
    edges = {}
    for path in SRC.rglob("*.py"):
        top = _top(path)
        for _, name in imported(path):
            parts = name.split(".")
            if len(parts) > 1 and parts[1] != top and _is_module(parts[1]):
                edges.setdefault(top, set()).add(parts[1])
    return edges


def test_no_import_circle():
    """No circle among the top-level modules, imports inside functions included."""
    edges = _graph()
    edges.pop("__init__", None)
    state, path = {}, []

    def visit(node):
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                pytest.fail("import circle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node)
