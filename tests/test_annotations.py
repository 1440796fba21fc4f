"""Public functions and methods carry type annotations on every parameter and on the return.

Public: a name not starting with ``_``, at a module's top level or in a public class (a class
at top level whose name does not start with ``_``). ``self`` and ``cls`` need no annotation.
The modules are read with :mod:`ast`, nothing is imported.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The packages whose public functions must be fully annotated: every package of the project.
PACKAGES = ["lowlevel", "midlevel", "tamp"]


def _missing(func: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> list[str]:
    """What of ``func``'s signature lacks an annotation: parameter names, and ``return``."""
    args = func.args
    params = [*args.posonlyargs, *args.args]
    is_static = any(isinstance(d, ast.Name) and d.id == "staticmethod" for d in func.decorator_list)
    if method and not is_static and params and params[0].arg in ("self", "cls"):
        params = params[1:]
    params += args.kwonlyargs
    params += [a for a in (args.vararg, args.kwarg) if a is not None]
    out = [a.arg for a in params if a.annotation is None]
    if func.returns is None:
        out.append("return")
    return out


def unannotated(path: Path) -> list[str]:
    """``module:function`` (or ``module:Class.method``) and what it lacks, for each public
    function of the module at ``path`` that is not fully annotated."""
    module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    functions = (ast.FunctionDef, ast.AsyncFunctionDef)
    found = []
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, functions) and not node.name.startswith("_"):
            found.append((node.name, _missing(node, method=False)))
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, functions) and not item.name.startswith("_"):
                    found.append((f"{node.name}.{item.name}", _missing(item, method=True)))
    return [f"{module}:{name} ({', '.join(lacks)})" for name, lacks in found if lacks]


@pytest.mark.parametrize("package", PACKAGES)
def test_public_functions_are_annotated(package):
    bad = [name for path in sorted((ROOT / package).rglob("*.py")) for name in unannotated(path)]
    assert not bad, "public functions without full annotations:\n" + "\n".join(bad)
