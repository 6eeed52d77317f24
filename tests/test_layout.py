"""The package's architecture, enforced: floors import only downward, no private name
crosses a module boundary (imported, or read as an attribute), function-level imports say
why, no module grows past 450 lines; the tests use the package's public names only.

The floors (bottom to top) are the subpackages of `FLOORS`; ``storage`` and ``testbed``
share a floor and do not import each other. The package root (``__init__.py``,
``__main__.py``) stands above every floor: it only re-exports.
"""

import ast
import shutil
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ltsf_jax"
TESTS = Path(__file__).resolve().parent
FLOORS = {
    "core": 0, "control": 1, "physics": 2, "solvers": 3, "analyses": 4, "storage": 5, "testbed": 5, "interface": 6,
}
ROOT_FLOOR = max(FLOORS.values()) + 1
MAX_LINES = 450
PUBLIC_UNDERSCORE = {"_replace", "_asdict", "_fields", "_make", "_exit"}  # namedtuple's API, os._exit


def _module_name(path: Path, package: Path) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _room(module: str) -> str:
    """``"physics"`` for ``ltsf_jax.physics.params``; ``""`` for the package root."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in FLOORS else ""


def _floor(module: str) -> int:
    room = _room(module)
    return FLOORS[room] if room else ROOT_FLOOR


def _imports(path: Path, package: Path):
    """``(line, target module, imported names, at module level)`` of every import of the
    package in ``path``; relative imports resolved."""
    module = _module_name(path, package)
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text(), str(path))
    top_level = {id(node) for node in tree.body}
    top_level |= {id(n) for node in tree.body if isinstance(node, ast.If) for n in node.body + node.orelse}  # `if TYPE_CHECKING:`
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            target, names = None, [a.name for a in node.names]
        else:
            continue
        if target is None:  # import a.b.c
            for name in names:
                if name.split(".")[0] == package.name or id(node) not in top_level:
                    yield node.lineno, name, [], id(node) in top_level
            continue
        if target.split(".")[0] != package.name:
            if id(node) not in top_level:
                yield node.lineno, target, names, False  # a function-level import of another library
            continue
        yield node.lineno, target, names, id(node) in top_level


def _is_module(name: str, package: Path) -> bool:
    path = package.parent / Path(*name.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def _explained(lines: list[str], lineno: int) -> bool:
    """A comment in the import's block of imports (blank lines between groups included)
    or on the line above it."""
    k = lineno - 1
    if "#" in lines[k]:
        return True
    while k > 0 and (lines[k - 1].strip().startswith(("import ", "from ")) or not lines[k - 1].strip()):
        k -= 1
        if "#" in lines[k]:
            return True
    return k > 0 and lines[k - 1].strip().startswith("#")


def private_attributes(path: Path) -> list[tuple[int, str]]:
    """``(line, "owner._name")`` of every read of a private attribute in ``path``, but on
    ``self`` and ``cls`` (a class's own) and the few public names that start with ``_``."""
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            owner = node.value.id if isinstance(node.value, ast.Name) else "..."
            if owner not in ("self", "cls") and node.attr not in PUBLIC_UNDERSCORE:
                out.append((node.lineno, f"{owner}.{node.attr}"))
    return out


def violations_in_tests(tests: Path = TESTS, package: Path = PACKAGE) -> list[str]:
    """The tests' breaches: a private name of the package, or of another test module,
    imported or read as an attribute."""
    out = []
    for path in sorted(tests.glob("*.py")):
        where = path.name
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                for alias in node.names:
                    private = alias.name.startswith("_") and not alias.name.startswith("__")
                    ours = node.module.split(".")[0] == package.name or (tests / f"{node.module}.py").exists()
                    if private and ours:
                        out.append(f"{where}:{node.lineno}: imports the private name {alias.name} from {node.module}")
        out += [f"{where}:{line}: reads the private attribute {name}" for line, name in private_attributes(path)]
    return out


def layering_violations(package: Path = PACKAGE) -> list[str]:
    """Every breach of the rules in this module's docstring, one line each."""
    out = []
    for path in sorted(package.rglob("*.py")):
        module = _module_name(path, package)
        lines = path.read_text().splitlines()
        where = f"{path.relative_to(package.parent)}"
        if len(lines) >= MAX_LINES:
            out.append(f"{where}: {len(lines)} lines (at most {MAX_LINES - 1})")
        for lineno, name in private_attributes(path):
            out.append(f"{where}:{lineno}: reads the private attribute {name}")
        for lineno, target, names, top in _imports(path, package):
            if not top and not _explained(lines, lineno):
                out.append(f"{where}:{lineno}: import of {target} inside a function without a comment saying why")
            if target.split(".")[0] != package.name:
                continue
            # `from target import name`: a submodule of target, or a name defined in target
            imported = [f"{target}.{n}" if _is_module(f"{target}.{n}", package) else target for n in names] or [target]
            for name, t in zip(names, imported):
                if name.startswith("_") and not name.startswith("__") and t == target:
                    out.append(f"{where}:{lineno}: imports the private name {name} from {target}")
            for t in set(imported):
                if not _room(module):
                    continue  # the package root re-exports from every floor
                if not _room(t):
                    out.append(f"{where}:{lineno}: imports the package root ({t}) from inside a floor")
                elif _room(t) != _room(module) and _floor(t) >= _floor(module):
                    out.append(f"{where}:{lineno}: {_room(module)} (floor {_floor(module)}) imports {t} "
                               f"({_room(t)}, floor {_floor(t)}): imports run downward only")
    return out


def test_the_package_keeps_its_floors():
    assert layering_violations() == []


def test_the_tests_use_public_names_only():
    assert violations_in_tests() == []


def test_every_floor_is_a_folder_and_every_module_on_a_floor():
    rooms = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert rooms == set(FLOORS)
    loose = {p.name for p in PACKAGE.glob("*.py")}
    assert loose == {"__init__.py", "__main__.py"}


def test_the_checker_catches_a_forbidden_import(tmp_path):
    """The rules can fail: an upward import, a private import across modules and an
    unexplained function-level import, planted in a copy of the package, are each reported."""
    copy = tmp_path / PACKAGE.name
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    params = copy / "physics" / "params.py"
    params.write_text(params.read_text() + "\nfrom ..solvers.options import RunOptions\n")
    loop = copy / "solvers" / "loop.py"
    loop.write_text(loop.read_text() + "\nfrom .layouts import _helper\n\n\ndef late():\n    import diffrax\n    return diffrax\n")
    batch = copy / "solvers" / "batch.py"
    batch.write_text(batch.read_text() + "\n\ndef peek(store):\n    return store._arrays\n")
    found = layering_violations(copy)
    assert any("physics/params.py" in v and "imports run downward only" in v for v in found), found
    assert any("solvers/loop.py" in v and "private name _helper" in v for v in found), found
    assert any("solvers/loop.py" in v and "import of diffrax inside a function" in v for v in found), found
    assert any("solvers/batch.py" in v and "private attribute store._arrays" in v for v in found), found
    assert len(found) == 4, found


def test_the_checker_catches_a_test_that_reaches_inside(tmp_path):
    """A test that imports a private name of the package or of another test module, or reads
    a private attribute, is reported; the tests as they are, not."""
    for path in TESTS.glob("*.py"):
        shutil.copy(path, tmp_path / path.name)
    planted = tmp_path / "test_planted.py"
    planted.write_text("from ltsf_jax.solvers.loop import _Lane\nfrom test_poincare import _helper\n\n\n"
                       "def test_x(store):\n    assert store._arrays\n")
    found = violations_in_tests(tmp_path)
    assert len(found) == 3 and all(v.startswith("test_planted.py") for v in found), found
