"""The package's structure: no import circles, a JAX-free document layer, facts written once.

The import graph is read from the source (every import statement, function-local ones too,
except those under ``if TYPE_CHECKING:``), so a circle hidden in a function body counts.
"""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "smcjax"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {
    _module_name(path): path
    for path in sorted(PACKAGE.rglob("*.py"))
    if "examples" not in path.relative_to(PACKAGE).parts
}


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports_of(name: str) -> set[str]:
    """Every module ``name`` imports: smcjax modules by full name, others by top package."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    skip = _type_checking_lines(tree)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                child = f"{module}.{alias.name}"
                found.add(child if child in MODULES else module)
    return {m if m.startswith("smcjax") else m.split(".")[0] for m in found}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), and self-loops."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph.get(v, ()):
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


GRAPH = {name: {m for m in imports_of(name) if m in MODULES} for name in MODULES}


def test_the_import_graph_has_no_circle():
    assert _cycles(GRAPH) == []


def test_the_cycle_finder_finds_a_circle_hidden_in_a_function():
    """The checker itself: a function-local import that closes a circle is found."""
    graph = {**GRAPH, "smcjax._spec.errors": {"smcjax.plants.base"}}
    assert any("smcjax._spec.errors" in cycle for cycle in _cycles(graph))


@pytest.mark.parametrize(
    "name", [m for m in MODULES if m.startswith(("smcjax._spec", "smcjax.bridge"))]
)
def test_documents_and_the_bridge_import_neither_jax_nor_numpy_from_smcjax(name):
    """The schema, the registry and the NumPy bridge run on a lab PC without JAX; the schema
    needs no NumPy either. Nothing they import from smcjax may import JAX."""
    banned = {"jax", "jaxlib", "equinox", "diffrax", "optax", "jaxtyping"}
    if name.startswith("smcjax._spec"):
        banned.add("numpy")
    seen, todo = set(), [name]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        imported = imports_of(module)
        assert not imported & banned, f"{module} imports {sorted(imported & banned)}"
        todo.extend(m for m in imported if m in MODULES and m != "smcjax")


def test_the_gains_schema_string_is_written_in_one_source_file():
    holders = [name for name, path in MODULES.items() if '"smcjax.gains/1"' in path.read_text()]
    assert holders == ["smcjax._spec.schema.gains"]
