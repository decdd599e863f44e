"""The layer rules of docs/ARCHITECTURE.md, enforced on every import of every module.

Each ``.py`` file of ``skycast/``, ``storage/`` (installed as ``skycast.storage``) and ``tasks/``
(``skycast.tasks``) is parsed with :mod:`ast` and every ``import`` / ``from ... import`` in it
is checked, wherever it stands: at module level, inside functions, methods, ``try`` blocks and
``if TYPE_CHECKING`` blocks (a lazy import is still a dependency, and lint misses it), and
``importlib.import_module("...")`` / ``__import__("...")`` calls with a literal name. Relative
imports are resolved against the module's installed package name.

- ``skycast/`` (pure science) never imports the orchestrator (``prefect``, ``prefect_dask``,
  ``dask.distributed`` / ``distributed``), the outer layers (``skycast.storage``,
  ``skycast.tasks``, ``skycast.flows``), nor a module whose job is file, network or process I/O
  (``os``, ``pathlib``, ``shutil``, ``tempfile``, ``glob``, ``zarr``, ``icechunk``, ``fsspec``,
  ``socket``, ``urllib``, ``requests``, ...).
- ``storage/`` never imports ``skycast.tasks``, ``skycast.flows`` or the orchestrator.
- ``tasks/`` never imports ``skycast.flows``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"skycast": "skycast", "storage": "skycast.storage", "tasks": "skycast.tasks"}
"""Source folder -> installed package name (setup.py's ROOTS)."""

ORCHESTRATOR = ("prefect", "prefect_dask", "distributed", "dask.distributed")
IO_MODULES = ("os", "pathlib", "shutil", "tempfile", "glob", "fnmatch", "zarr", "icechunk",
              "fsspec", "s3fs", "gcsfs", "socket", "urllib", "requests", "http", "ftplib",
              "sqlite3", "h5py", "netCDF4", "imageio", "subprocess", "multiprocessing",
              "pickle", "shelve", "csv", "fcntl", "mmap")
BANNED = {
    "skycast": ORCHESTRATOR + IO_MODULES + ("skycast.storage", "skycast.tasks",
                                            "skycast.flows", "storage", "tasks", "flows"),
    "storage": ORCHESTRATOR + ("skycast.tasks", "skycast.flows", "tasks", "flows"),
    "tasks": ("skycast.flows", "flows"),
}


def _module_name(folder: str, path: Path) -> str:
    rel = path.relative_to(ROOT / folder).with_suffix("")
    parts = [p for p in rel.parts if p != "__init__"]
    return ".".join([LAYERS[folder], *parts])


def imported_names(path: Path, module: str) -> list[tuple[int, str]]:
    """Every module a file imports, anywhere in it: ``[(line, absolute dotted name)]``.

    ``from a import b`` yields ``a`` and ``a.b`` (``b`` may be a submodule); a relative import
    is resolved against ``module`` (the file's installed dotted name).
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base if is_pkg else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names if a.name != "*"]
        elif isinstance(node, ast.Call) and _is_dynamic_import(node.func) and node.args \
                and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            out.append((node.lineno, node.args[0].value))  # importlib.import_module("x.y")
    return out


def _is_dynamic_import(func: ast.expr) -> bool:
    """``importlib.import_module(...)``, ``import_module(...)`` or ``__import__(...)``."""
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    return name in ("import_module", "__import__")


def _banned(name: str, banned: tuple[str, ...]) -> str | None:
    for b in banned:
        if name == b or name.startswith(b + "."):
            return b
    return None


def violations(folder: str) -> list[str]:
    out = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        if ".venv" in path.parts:
            continue
        mod = _module_name(folder, path)
        for line, name in imported_names(path, mod):
            # skycast.<x> for x in storage/tasks/flows is an outer layer; skycast.* otherwise ok
            hit = _banned(name, BANNED[folder])
            if hit is not None:
                out.append(f"{path.relative_to(ROOT)}:{line} imports {name} ({hit} is not "
                           f"allowed in {folder}/)")
    return out


@pytest.mark.parametrize("folder", sorted(LAYERS))
def test_layer_rules(folder):
    bad = violations(folder)
    assert not bad, "layer rule broken:\n" + "\n".join(bad)


def test_the_walker_sees_lazy_relative_and_nested_imports(tmp_path, monkeypatch):
    """The checker itself: a lazy import in a method, a relative import and a try block."""
    src = tmp_path / "skycast" / "detect"
    src.mkdir(parents=True)
    f = src / "bad.py"
    f.write_text("import numpy\n"
                 "class A:\n"
                 "    def m(self):\n"
                 "        try:\n"
                 "            from prefect import task\n"
                 "        except ImportError:\n"
                 "            pass\n"
                 "def g():\n"
                 "    from ..tasks import detect\n"
                 "    import os.path\n"
                 "    from skycast.storage.archive import Archive\n"
                 "    from dask import distributed\n"
                 "    importlib.import_module('skycast.flows.cli')\n"
                 "    __import__('zarr')\n")
    monkeypatch.setattr(f"{__name__}.ROOT", tmp_path)
    bad = violations("skycast")
    joined = "\n".join(bad)
    assert "bad.py:5 imports prefect" in joined
    assert "bad.py:9 imports skycast.tasks" in joined
    assert "bad.py:10 imports os.path" in joined
    assert "bad.py:11 imports skycast.storage.archive" in joined
    assert "bad.py:12 imports dask.distributed" in joined
    assert "bad.py:13 imports skycast.flows.cli" in joined
    assert "bad.py:14 imports zarr" in joined
    assert not any(":1 " in b for b in bad)  # numpy is fine


def test_every_folder_has_modules():
    """The walk reads real files (a moved folder would make the rule vacuous)."""
    for folder in LAYERS:
        assert len(list((ROOT / folder).rglob("*.py"))) > 5, folder
