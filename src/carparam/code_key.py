"""The code part of a stage's cache key: the carparam modules of the code it runs, found by their imports.

The code part of a stage's key is the sha256 of the source bytes of the carparam modules of the
code it runs (:func:`stage_closure`, found with :mod:`ast`, never by importing): its module, what
that imports at module level and what the definitions its class uses import inside their bodies,
transitively. A name taken from a package counts as the submodule its ``__init__`` re-exports it
from; the contract modules (:mod:`carparam.stage`, :mod:`carparam.inputs`) are hashed without following what
they import to read the car folder (whose content enters the key by value); a stage that reads the
vehicle XML gets the XML reader's closure. Comment-only and docstring edits of a module in the
closure DO count (the bytes are hashed: simple, and never stale); edits of modules outside the
closure never rerun the stage.
"""

from __future__ import annotations

import ast
import hashlib
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from carparam.errors import StageError

if TYPE_CHECKING:
    from carparam.stage import Stage

_SRC = Path(__file__).resolve().parent  # src/carparam


#: modules hashed into every key that holds them, whose imports are not followed: the stage contract
#: (what it imports reads the car folder, whose content enters the key by value: files by sha256, the
#: options table, the vehicle values)
CONTRACT_MODULES = ("carparam.stage", "carparam.inputs")
#: modules never part of a key: the list of stages (which stages exist changes no stage's result)
UNKEYED_MODULES = ("carparam.registry",)
#: the reader whose output a stage that reads the vehicle XML gets (keyed by value, code by closure)
VEHICLE_READER = "carparam.io.vehicle"


def _module_file(module: str, root: Path) -> Path | None:
    parts = module.split(".")
    if parts[0] != "carparam":
        return None
    base = root.joinpath(*parts[1:])
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


_PARSE_LOCK = threading.Lock()  # ast.parse is not thread-safe in CPython 3.11 (concurrent stages)
_TREES: dict = {}  # (path, sha256 of the source) -> ast tree


def _tree(path: Path) -> ast.Module:
    source = path.read_bytes()
    key = (str(path), hashlib.sha256(source).hexdigest())
    with _PARSE_LOCK:
        if key not in _TREES:
            _TREES[key] = ast.parse(source, filename=str(path))
        return _TREES[key]


def _from_base(node: ast.ImportFrom, package: str) -> str:
    if not node.level:
        return node.module or ""
    base_parts = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(base_parts + ([node.module] if node.module else []))


def _reexport(init: Path, name: str, package: str) -> str | None:
    """The module a package ``__init__`` takes ``name`` from (``from .maps import AeroMap``), or None."""
    for node in _tree(init).body:
        if isinstance(node, ast.ImportFrom) and any((a.asname or a.name) == name for a in node.names):
            base = _from_base(node, package)
            return f"{base}.{name}" if _module_file(f"{base}.{name}", init.parents[1]) else base
    return None


def _resolve(base: str, name: str, root: Path) -> str:
    """The module ``from base import name`` runs code of: ``base.name`` if a module, the submodule
    a package re-exports ``name`` from, else ``base`` itself."""
    if _module_file(f"{base}.{name}", root) is not None:
        return f"{base}.{name}"
    path = _module_file(base, root)
    if path is not None and path.name == "__init__.py":
        return _reexport(path, name, base) or base
    return base


def _imports_in(nodes, package: str, root: Path) -> list[str]:
    """Modules imported anywhere inside ``nodes`` (``from a import b``: ``a.b`` where a module)."""
    names = []
    for top in nodes:
        for node in ast.walk(top):
            if isinstance(node, ast.Import):
                names += [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _from_base(node, package)
                names += [_resolve(base, a.name, root) for a in node.names]
    return names


def _package_of(module: str, path: Path) -> str:
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def module_closure(module: str, *, root: str | Path | None = None) -> list[Path]:
    """The carparam source files that ``module`` imports, transitively (sorted).

    Follows ``import carparam.x``, ``from carparam.x import y`` and relative imports anywhere in a
    module (also inside functions), through :mod:`ast`. A name taken from a package (``from
    carparam.aero import AeroMap``) counts as the submodule its ``__init__`` re-exports it from, so
    a package's other modules stay out; a package's ``__init__`` is in only where a name is defined
    there. :data:`CONTRACT_MODULES` are in, their imports not followed; :data:`UNKEYED_MODULES` are
    out.

    Parameters
    ----------
    module : str
        Dotted name, e.g. ``"carparam.stages.static"``.
    root : path, optional
        The ``carparam`` package folder (default: this installation's).
    """
    root = _SRC if root is None else Path(root)
    return _closure([module], root)


def _closure(todo: list[str], root: Path) -> list[Path]:
    seen: set = set()
    files: set = set()
    while todo:
        mod = todo.pop()
        if mod in seen or mod in UNKEYED_MODULES:
            continue
        seen.add(mod)
        path = _module_file(mod, root)
        if path is None:
            continue
        files.add(path)
        if mod not in CONTRACT_MODULES:
            todo += _imports_in([_tree(path)], _package_of(mod, path), root)
    return sorted(files)


def _reachable(tree: ast.Module, start: str) -> list[ast.AST]:
    """The module-level definitions ``start`` uses, transitively (itself included)."""
    defs: dict[str, ast.AST] = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defs[node.name] = node
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        defs[n.id] = node
    todo, seen = [start], set()
    while todo:
        name = todo.pop()
        if name in seen or name not in defs:
            continue
        seen.add(name)
        todo += [n.id for n in ast.walk(defs[name]) if isinstance(n, ast.Name)]
    return [defs[n] for n in seen]


def stage_closure(stage: Stage, *, root: str | Path | None = None) -> list[Path]:
    """The carparam source files of the code that ``stage`` runs (sorted): its code key.

    Its module, what the module imports at module level, what the definitions its class uses
    (methods, helpers, options models, transitively) import inside their bodies, each with its
    :func:`module_closure`; and :data:`VEHICLE_READER`'s closure where the stage reads the vehicle
    XML. Of a module holding several stages (``carparam/stages/aero.py``), each stage's key thus
    covers its own imports only: the training's code is not in the validation's key.
    """
    root = _SRC if root is None else Path(root)
    module = type(stage).__module__
    path = _module_file(module, root)
    if path is None:
        raise StageError(f"stage {stage.name}: module {module} is not a carparam module under {root}")
    tree = _tree(path)
    package = _package_of(module, path)
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    used = _reachable(tree, type(stage).__name__)
    todo = _imports_in(top, package, root) + _imports_in(used, package, root)
    if stage.reads_vehicle:
        todo.append(VEHICLE_READER)
    return sorted({path, *_closure(todo, root)})


def files_hash(files: list[Path], root: str | Path | None = None) -> str:
    """sha256 (16 hex) of source files (relative path + bytes of each)."""
    root_path = _SRC if root is None else Path(root)
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(root_path).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def closure_hash(module: str, *, root: str | Path | None = None) -> str:
    """sha256 (16 hex) of the files of :func:`module_closure` (relative path + bytes of each)."""
    return files_hash(module_closure(module, root=root), root)
