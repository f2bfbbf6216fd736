"""The house rules the code can be held to: imports run downhill, no private names cross
packages, files stay small."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cgtl_lr"

# The data flow, bottom up: a package may import its own floor and the floors below it.
FLOORS = [
    {"paths", "utils", "physics"},
    {"sim"},
    {"rollout"},
    {"datasets"},
    {"policies"},
    {"recorders"},
    {"learning"},
    {"evaluation"},
    {"scripts"},
]
FLOOR = {name: i for i, names in enumerate(FLOORS) for name in names}
# One cohesive algorithm each, longer than the ~400 lines a module otherwise keeps to.
LONG_MODULES = {"physics/pead.py": "PE-AD's closed forms, their series and the reference solvers"}


def modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        yield rel, ast.parse(path.read_text(), str(path))


def package_of(rel: Path) -> str:
    return rel.parts[0].removesuffix(".py") if len(rel.parts) > 1 or rel.name != "__init__.py" else ""


def cgtl_imports(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("cgtl_lr."):
            yield node, node.module.split(".")[1], [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("cgtl_lr."):
                    yield node, alias.name.split(".")[1], []


def test_imports_run_downhill():
    uphill = []
    for rel, tree in modules():
        here = package_of(rel)
        if here not in FLOOR:
            continue
        for node, there, _ in cgtl_imports(tree):
            if there in FLOOR and FLOOR[there] > FLOOR[here]:
                uphill.append(f"{rel}:{node.lineno} imports cgtl_lr.{there}")
    assert not uphill, "imports that run back up the data flow:\n" + "\n".join(uphill)


def test_no_private_names_cross_packages():
    crossing = []
    for rel, tree in modules():
        for node, there, names in cgtl_imports(tree):
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private and there != package_of(rel):
                crossing.append(f"{rel}:{node.lineno} imports {private} from cgtl_lr.{there}")
    assert not crossing, "\n".join(crossing)


def test_every_package_has_a_floor_and_modules_stay_small():
    packages = {package_of(rel) for rel, _ in modules()} - {""}
    assert packages <= set(FLOOR), f"packages without a floor: {sorted(packages - set(FLOOR))}"
    long = {str(rel): len(path.read_text().splitlines())
            for rel, path in ((p.relative_to(PACKAGE), p) for p in PACKAGE.rglob("*.py"))
            if len(path.read_text().splitlines()) > 450 and str(rel) not in LONG_MODULES}
    assert not long, f"modules over 450 lines: {long}"
