"""The package's layers (docs/architecture.md): no module imports a module above it.

Every ``import`` of a ``scooter_drake`` module, at module level or inside a function, is read
from the source with :mod:`ast` and checked against the layer table below; the table is the one
docs/architecture.md draws. A module missing from the table fails the test, so a new module has
to be placed in a layer on purpose.
"""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "scooter_drake"

# Bottom to top; a module may import modules of its own layer or below. Entries are module
# names relative to the package; "x.*" stands for every module of the sub-package x.
LAYERS = (
    ("schema", "io", "yaml_io"),
    (
        "models.*",
        "systems.*",
        "runs",
        "runs.format",
        "runs.validate",
        "runs.io",
        "runs.check",
        "runs.processing",
        "runs.sensors",
        "runs.synthetic",
        "viz",
        "data.*",
    ),  # fmt: skip
    ("config", "parameters"),
    ("layout",),
    ("effects.*", "rider"),
    ("diagram",),
    ("simulate",),
    ("executors", "runs.rig", "modes", "modes.*", "evaluation.*"),
    ("tuning.*", "sweep", "sweep.*"),
    ("diagnosis.*",),
    ("cli", "cli_checks"),
)


def module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(name: str) -> int:
    best = None
    for number, entries in enumerate(LAYERS):
        for entry in entries:
            if entry.endswith(".*"):
                prefix = entry[:-2]
                if name == prefix or name.startswith(prefix + "."):
                    best = number
            elif name == entry:
                return number
    if best is None:
        raise KeyError(name)
    return best


def project_imports(path: pathlib.Path) -> list[tuple[int, str]]:
    """(line, module) of every scooter_drake module ``path`` imports (relative ones resolved)."""
    return imports_in(path.read_text(), module_name(path), path.name == "__init__.py")


def imports_in(text: str, name: str, is_package: bool) -> list[tuple[int, str]]:
    """(line, module) of every scooter_drake module the source ``text`` of module ``name``
    imports."""
    here = name.split(".")
    package = here if is_package else here[:-1]
    found = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join(["scooter_drake", *base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            names = [module]
            # ``from scooter_drake.effects import brake_actuation`` imports a submodule
            names += [f"{module}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            if name == "scooter_drake" or not name.startswith("scooter_drake."):
                continue
            relative = name.removeprefix("scooter_drake.")
            if (PACKAGE / relative.replace(".", "/")).with_suffix(".py").is_file() or (
                PACKAGE / relative.replace(".", "/") / "__init__.py"
            ).is_file():
                found.append((node.lineno, relative))
    return found


SOURCES = sorted(p for p in PACKAGE.rglob("*.py") if "sdf" not in p.relative_to(PACKAGE).parts)


def test_every_module_has_a_layer():
    missing = []
    for path in SOURCES:
        try:
            layer_of(module_name(path) or "__init__")
        except KeyError:
            if module_name(path):  # the package's own __init__ is empty
                missing.append(module_name(path))
    assert not missing, f"modules not placed in a layer (tests/test_architecture.py): {missing}"


def upward(text: str, name: str, is_package: bool = False) -> list[str]:
    own = layer_of(name)
    return [
        f"line {line}: {target} (layer {layer_of(target)})"
        for line, target in imports_in(text, name, is_package)
        if layer_of(target) > own
    ]


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: module_name(p) or "__init__")
def test_no_module_imports_a_module_above_it(path):
    name = module_name(path)
    if not name:
        return
    found = upward(path.read_text(), name, path.name == "__init__.py")
    assert not found, f"{name} (layer {layer_of(name)}) imports from above: {found}"


def test_the_checker_sees_upward_imports():
    """The check can fail: imports from above, at module level, inside a function and
    relative, are each caught; imports from below are not."""
    assert upward("from scooter_drake.diagram import MakeScooterDiagram\n", "schema")
    assert upward("def f():\n    import scooter_drake.cli\n", "simulate")
    assert upward("from .report import diagnose\n", "diagnosis.residuals") == []  # same layer
    assert upward("from ..tuning import solvers\n", "evaluation.cost")
    assert upward("from scooter_drake.effects import aero_drag\n", "config")
    assert not upward("from scooter_drake.schema import TIME\n", "cli")


def test_only_the_effect_registry_imports_project_modules_by_name():
    """No import through importlib of the project's own packages except the effect registry's
    discovery of its own package (scooter_drake/effects/__init__.py)."""
    offenders = []
    for path in SOURCES:
        text = path.read_text()
        if "import_module(" in text and module_name(path) != "effects":
            offenders.append(module_name(path))
    assert not offenders, offenders
