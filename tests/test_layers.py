"""The package's layers (crackle/__init__.py): every import among crackle's modules, function-
local ones included, goes down a layer or stays in its folder, and no import circle exists.
Read with ``ast``, nothing is imported."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "python" / "crackle"

#: folder (or top-level module) -> layer; a module imports only from lower layers or its folder
LAYERS = {
    "_core": 0, "base": 0,
    "mesh": 1,
    "config": 2,
    "sim": 3,
    "outputs": 4,
    "analysis": 5, "api": 5,
    "cli": 6, "blender": 6,
    "__main__": 7,
}


def modules(pkg: Path = PKG) -> dict[str, Path]:
    out = {}
    for p in pkg.rglob("*.py"):
        parts = list(p.relative_to(pkg.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def imports(name: str, path: Path, mods: dict[str, Path]) -> list[tuple[str, int]]:
    """(imported crackle module, line) for every import in the file, relative ones resolved;
    ``from pkg import mod`` counts as importing ``pkg.mod``."""
    here = name.split(".") if path.name != "__init__.py" else name.split(".") + ["__init__"]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                mod = ".".join(here[: len(here) - node.level] + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "crackle":
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                found.append((sub if sub in mods or sub == "crackle._core" else mod, node.lineno))
        elif isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "crackle"]
    return found


def layer_of(mod: str) -> tuple[str, int] | None:
    """(folder, layer) of a module; None for the package facade ``crackle`` itself."""
    parts = mod.split(".")
    if len(parts) < 2:
        return None
    return parts[1], LAYERS[parts[1]]


def graph(pkg: Path = PKG):
    """{module: {imported module: line}} over the modules that are not package facades."""
    mods = modules(pkg)
    g = {}
    for name, path in mods.items():
        if path.name == "__init__.py":
            continue
        deps = {}
        for mod, line in imports(name, path, mods):
            while mod not in mods and mod != "crackle._core" and "." in mod:
                mod = mod.rpartition(".")[0]
            if mod != name:
                deps.setdefault(mod, line)
        g[name] = deps
    return g


def violations(pkg: Path = PKG) -> list[str]:
    """Upward imports, imports of the facade, and import circles, one line each."""
    mods = modules(pkg)
    g = graph(pkg)
    bad = []
    for name, deps in sorted(g.items()):
        here = layer_of(name)
        for mod, line in sorted(deps.items()):
            where = f"{mods[name].relative_to(pkg.parent)}:{line}"
            if mod in mods and mods[mod].name == "__init__.py" and mod != "crackle.base":
                bad.append(f"{where}: {name} imports the package facade {mod}")
                continue
            there = layer_of(mod)
            if here is None or there is None:
                continue
            if there[1] > here[1] or (there[1] == here[1] and there[0] != here[0]):
                bad.append(f"{where}: {name} (layer {here[1]}, {here[0]}/) imports {mod} "
                           f"(layer {there[1]}, {there[0]}/): upward")
    # circles: strongly connected components (Tarjan)
    index, low, stack, on, counter = {}, {}, [], set(), [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, {}):
            if w not in g:
                continue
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
                edges = [f"{a} -> {b} (line {g[a][b]})" for a in sorted(comp) for b in g[a] if b in comp]
                bad.append("import circle: " + "; ".join(edges))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return bad


def test_every_folder_has_a_layer():
    folders = {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    top = {p.stem for p in PKG.glob("*.py") if p.stem != "__init__"}
    assert folders | top <= set(LAYERS), f"no layer for {sorted((folders | top) - set(LAYERS))}"


def test_imports_only_go_down_and_never_in_circles():
    bad = violations()
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_planted_upward_import(tmp_path):
    import shutil

    copy = tmp_path / "crackle"
    shutil.copytree(PKG, copy, ignore=shutil.ignore_patterns("*.so", "__pycache__", "*.toml"))
    geometry = copy / "base" / "geometry.py"
    geometry.write_text(geometry.read_text() + "\n\ndef _planted():\n    from crackle.outputs import post\n")
    bad = violations(copy)
    assert any("crackle.base.geometry" in b and "crackle.outputs.post" in b and "upward" in b for b in bad), bad
    assert any(b.startswith("import circle") and "crackle.base.geometry" in b for b in bad), bad


def _design_refs(paths) -> list[str]:
    hits = []
    for p in paths:
        for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            if re.search(r"\bDESIGN\b", line):
                hits.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()}")
    return hits


def test_no_reference_to_the_design_document_in_python_or_tests():
    files = [p for p in (ROOT / "python").rglob("*") if p.suffix in (".py", ".pyi", ".toml")]
    files += [p for p in (ROOT / "tests").rglob("*.py") if p.name != "test_layers.py"]
    hits = _design_refs(files)
    assert not hits, "\n".join(hits)


def test_no_reference_to_the_design_document_in_the_rust_crates():
    hits = _design_refs(sorted((ROOT / "crates").rglob("*.rs")))
    assert not hits, "\n".join(hits)
