"""Hash of the code a stage runs: its module and every project module it imports, transitively.

Found by reading import statements (ast), not by importing: `g2v status` must not pay for torch. Imports inside
functions count too, so a lazily imported helper is still part of the stage's code. Only modules of the project's
own packages are followed; third-party libraries are pinned by pyproject.toml instead.
"""
from __future__ import annotations

import ast
import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROJECT_PACKAGES = ("g2v",)
# Imported by domain code for the catalog's file names (pipeline.path), but not hashed with it: a stage's key
# holds its own outputs' names instead (pipeline.writes_key), so editing one stage's line in g2v/pipeline.py
# re-keys that stage and what reads it, not every stage and clip unit.
NOT_FOLLOWED = ("g2v.pipeline",)


@lru_cache(maxsize=None)
def module_file(module: str) -> Path | None:
    parts = module.split(".")
    if parts[0] not in PROJECT_PACKAGES:
        return None
    base = ROOT.joinpath(*parts)
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def _package_of(module: str, is_package: bool) -> str:
    return module if is_package else module.rpartition(".")[0]


# Parsing is most of the cost of `g2v status`: the import lists of unchanged files are kept on disk.
_DISK: dict[str, list] = {}
_DISK_DIRTY = False


def load_import_cache(path: Path) -> None:
    global _DISK
    try:
        _DISK = json.loads(path.read_text())
    except (OSError, ValueError):
        _DISK = {}


def save_import_cache(path: Path) -> None:
    global _DISK_DIRTY
    if not _DISK_DIRTY:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_DISK))
    os.replace(tmp, path)
    _DISK_DIRTY = False


def _imports(path: Path, mtime_ns: int) -> tuple[str, ...]:
    global _DISK_DIRTY
    size = path.stat().st_size
    entry = _DISK.get(str(path))
    if entry is not None and entry[0] == mtime_ns and entry[1] == size:
        return tuple(entry[2])
    found = _parse_imports(path, mtime_ns)
    _DISK[str(path)] = [mtime_ns, size, list(found)]
    _DISK_DIRTY = True
    return found


@lru_cache(maxsize=None)
def _parse_imports(path: Path, mtime_ns: int) -> tuple[str, ...]:
    """Project modules named by the import statements of one file (mtime in the cache key)."""
    rel = path.relative_to(ROOT)
    is_package = path.name == "__init__.py"
    module = ".".join(rel.with_suffix("").parts[:-1] if is_package else rel.with_suffix("").parts)
    tree = ast.parse(path.read_bytes(), filename=str(path))
    found: list[str] = []
    for node in _statements(tree.body):
        if isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = _package_of(module, is_package)
                for _ in range(node.level - 1):
                    pkg = pkg.rpartition(".")[0]
                base = f"{pkg}.{node.module}" if node.module else pkg
            else:
                base = node.module or ""
            found.append(base)
            # `from pkg import name` may name a submodule.
            found.extend(f"{base}.{alias.name}" for alias in node.names)
    return tuple(m for m in found if m.split(".")[0] in PROJECT_PACKAGES)


def _statements(body: list[ast.stmt]):
    """Every statement, nested ones included; imports are statements, so expressions need no visit (a full
    ast.walk costs most of `g2v status`'s time)."""
    for node in body:
        yield node
        for name in ("body", "orelse", "finalbody", "handlers", "cases"):
            inner = getattr(node, name, None)
            if isinstance(inner, list) and inner and isinstance(inner[0], (ast.stmt, ast.excepthandler,
                                                                             ast.match_case)):
                yield from _statements(inner)


def closure(module: str) -> list[Path]:
    """Files of `module` and of every project module it imports, with their packages' __init__ files."""
    seen: set[Path] = set()
    todo = [module]
    while todo:
        name = todo.pop()
        parts = name.split(".")
        if name in NOT_FOLLOWED:
            continue
        # Importing a.b.c runs a/__init__, a/b/__init__ too.
        for i in range(1, len(parts) + 1):
            f = module_file(".".join(parts[:i]))
            if f is None or f in seen:
                continue
            seen.add(f)
            todo.extend(_imports(f, f.stat().st_mtime_ns))
    return sorted(seen)


def code_files(module: str) -> dict[str, str]:
    """{relative path: sha256 of its bytes} for the module's closure."""
    out = {}
    for f in closure(module):
        out[f.relative_to(ROOT).as_posix()] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def code_hash(files: dict[str, str]) -> str:
    h = hashlib.sha256()
    for rel in sorted(files):
        h.update(rel.encode() + b"\0" + files[rel].encode() + b"\n")
    return h.hexdigest()
