"""Sphinx configuration of mesoloop's documentation.

Build (from the repository root): ``pip install -e ".[docs]" && sphinx-build -W docs
docs/_build``; the pages land in ``docs/_build/index.html``. The user guide is the Markdown
pages beside this file (myst-parser); the API reference is written here, at build time,
into ``docs/api/`` from each public module's ``__all__`` (an object is documented once, on
the page of the shortest public module that exports it: ``mesoloop.network.find_loops``,
not ``mesoloop.network.loops.find_loops``). Nothing is executed but the imports.

numpydoc checks every documented function, method and class; ``numpydoc_validation_checks``
below is what fails the build:

- ``PR01``: a parameter that the docstring's Parameters section does not document (so a
  function with parameters and no Parameters section fails);
- ``RT01``: no Returns section in a function or method that returns a value.

A class whose docstring has an Attributes section (a result or a parameter set, made by
the library rather than by hand) is not asked for Parameters as well.
"""

import importlib
import inspect
import pkgutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))  # the checkout's package, installed or not

import mesoloop  # noqa: E402

project = "mesoloop"
author = "the mesoloop authors"
release = mesoloop.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_title = f"mesoloop {release}"

autosummary_generate = False  # the pages are written below, one per object
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the docstrings state the types
numpydoc_show_class_members = False
numpydoc_validation_checks = {"PR01", "RT01"}
numpydoc_validation_overrides = {"PR01": [r"Attributes\n\s*-{3,}"]}
myst_heading_anchors = 3

# -- the API reference ------------------------------------------------------------------


def _public_modules():
    names = ["mesoloop"]
    for info in pkgutil.walk_packages(mesoloop.__path__, "mesoloop."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def _exports(modules):
    """``{module: [(name, object)]}`` of each module's ``__all__`` (functions and classes),
    and the canonical ``module.name`` of every object."""
    exports, home = {}, {}
    for modname in modules:
        module = importlib.import_module(modname)
        items = []
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            items.append((name, obj))
            here = f"{modname}.{name}"
            known = home.get(id(obj))
            if known is None or here.count(".") < known.count("."):
                home[id(obj)] = here
        exports[modname] = items
    return exports, home


def _title(text, char="="):
    return f"{text}\n{char * len(text)}\n"


def write_api(out=HERE / "api"):
    """Write ``api/index.rst``, a page per public module and per object it owns."""
    out.mkdir(exist_ok=True)
    for old in out.glob("*.rst"):
        old.unlink()
    modules = _public_modules()
    exports, home = _exports(modules)
    for modname in modules:
        own = [(n, o) for n, o in exports[modname] if home[id(o)] == f"{modname}.{n}"]
        others = [(n, o) for n, o in exports[modname] if home[id(o)] != f"{modname}.{n}"]
        lines = [_title(f"``{modname}``"), f".. automodule:: {modname}\n   :no-members:\n"]
        if own:
            lines += [".. autosummary::\n   :nosignatures:\n"]
            lines += [f"   {n}" for n, _ in own]
            lines += ["", ".. toctree::\n   :hidden:\n"]
            lines += [f"   {modname}.{n}" for n, _ in own]
            lines.append("")
        if others:
            lines.append("Also exported here (documented where they are public first):\n")
            lines += [f"- :{'class' if inspect.isclass(o) else 'func'}:`~{home[id(o)]}`"
                      for n, o in others]
            lines.append("")
        (out / f"{modname}.rst").write_text("\n".join(lines), encoding="utf-8")
        for name, obj in own:
            full = f"{modname}.{name}"
            if inspect.isclass(obj):
                body = f".. autoclass:: {full}\n   :members:\n   :show-inheritance:\n"
            else:
                body = f".. autofunction:: {full}\n"
            (out / f"{full}.rst").write_text(_title(f"``{full}``") + "\n" + body,
                                             encoding="utf-8")
    index = [_title("API reference"),
             "Every public module, with what its ``__all__`` exports.\n",
             ".. toctree::\n   :maxdepth: 1\n"] + [f"   {m}" for m in modules]
    (out / "index.rst").write_text("\n".join(index) + "\n", encoding="utf-8")


write_api()
