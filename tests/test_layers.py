"""No subpackage of recede reaches into another one's private modules or private names.

A subpackage (``recede.mpc``, ``recede.sets``, ...) offers what others may use through its ``__init__``; the
top-level private modules (``recede._validate``, ``recede._controller``, ``recede._lazy``) are the shared
internals every subpackage may import. The layering itself (lower layers never import higher ones, sim never
imports mpc) is import-linter's job in ``make test``.
"""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "recede"


def _imports(path: Path, root: Path):
    """``(line, target module parts, imported names)`` of every import of recede in a module under ``root``
    (the folder of the package ``recede``)."""
    package = ["recede", *path.relative_to(root).parts[:-1]]
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = base + (node.module.split(".") if node.module else [])
            elif node.module and node.module.split(".")[0] == "recede":
                target = node.module.split(".")
            else:
                continue
            yield node.lineno, target, [alias.name for alias in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "recede":
                    yield node.lineno, alias.name.split("."), []


def cross_private_imports(root: Path = SRC) -> list[str]:
    found = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        own = rel.parts[0] if len(rel.parts) > 1 else None  # the subpackage a module belongs to
        for line, target, names in _imports(path, root):
            inner = target[1:]
            if not inner or inner[0] == own or (len(inner) == 1 and inner[0].startswith("_")):
                continue  # within its own subpackage, or a shared top-level internal (recede._validate)
            private_module = any(part.startswith("_") for part in inner[1:])
            private_names = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if inner[0].startswith("_"):
                private_names = []  # names of a shared internal module are meant to be shared
            if private_module or private_names:
                found.append(f"{rel}:{line} imports {'.'.join(target)} {', '.join(private_names)}".rstrip())
    return found


def test_no_subpackage_imports_another_ones_private_modules():
    assert cross_private_imports() == []


@pytest.mark.parametrize("source, expected", [
    ("from ..mpc._predictive import _Predictor\n", "imports recede.mpc._predictive"),
    ("from ...systems._dc import dc_parts\n", "imports recede.systems._dc"),
    ("from recede.qp._lp import shared_program\n", "imports recede.qp._lp"),
    ("from ..estimation import _frozen\n", "imports recede.estimation _frozen"),
    ("import recede.sets._polytope_ops\n", "imports recede.sets._polytope_ops"),
])
def test_the_check_finds_each_form_of_a_cross_private_import(tmp_path, source, expected):
    """The scan itself can fail: each form of the forbidden import, written into a module, is reported."""
    module = tmp_path / "codegen" / "_probe.py"  # recede.codegen._probe
    module.parent.mkdir(parents=True)
    module.write_text(source.replace("from ...", "from ..", 1))
    (tmp_path / "codegen" / "_fine.py").write_text("from .._validate import describe\nfrom ._own import _x\n")
    found = cross_private_imports(tmp_path)
    assert len(found) == 1 and expected.split(" imports ")[-1] in found[0]
