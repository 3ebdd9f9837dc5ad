"""The house rules on imports, read from the source (AST): no import cycle among the project's modules, and no
library module importing a CLI module (`tsotan_dist.cli`, `tsotan_dist.commands.*`); `tsotan_view` is a library.

Every import counts, also one inside a function (a deferred import hides a cycle, it does not break it), except
under ``if TYPE_CHECKING:`` (never run) and ``if __name__ == "__main__":`` (run only as a program, never on
import). Importing a module's own parent package is not an edge: Python loads parents first anyway.
"""

import ast
from pathlib import Path

import networkx as nx
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("tsotan_dist", "tsotan_view", "agents", "coordinator")
CLI = ("tsotan_dist.cli", "tsotan_dist.__main__", "tsotan_dist.commands")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules() -> dict[str, Path]:
    return {module_name(path): path for package in PACKAGES for path in (REPO / package).rglob("*.py")}


def _skipped(node: ast.If) -> bool:
    test = ast.unparse(node.test)
    return test in ("TYPE_CHECKING", "typing.TYPE_CHECKING") or test.replace("'", '"') == '__name__ == "__main__"'


def imported(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules `name` imports."""
    is_package = path.name == "__init__.py"
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _skipped(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            for alias in node.names:
                found.add(f"{source}.{alias.name}" if f"{source}.{alias.name}" in known else source)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    targets = set()
    for target in found:
        while target and target not in known:        # `import a.b.c` of a name inside module a.b
            target = target.rpartition(".")[0]
        if target and target != name and not name.startswith(f"{target}."):
            targets.add(target)
    return targets


def import_graph(replaced: dict[str, Path] | None = None) -> nx.DiGraph:
    """Module -> the project modules it imports; `replaced` reads some modules from other files."""
    modules = {**project_modules(), **(replaced or {})}
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for name, path in modules.items():
        graph.add_edges_from((name, target) for target in imported(name, path, set(modules)))
    return graph


def is_cli(name: str) -> bool:
    return any(name == cli or name.startswith(f"{cli}.") for cli in CLI)


def cycles(graph: nx.DiGraph) -> list[list[str]]:
    return [sorted(component) for component in nx.strongly_connected_components(graph) if len(component) > 1]


def cli_imports(graph: nx.DiGraph) -> list[tuple[str, str]]:
    return sorted((source, target) for source, target in graph.edges if is_cli(target) and not is_cli(source))


def test_the_graph_sees_the_imports():
    graph = import_graph()
    assert graph.has_edge("tsotan_dist.paths.registry", "tsotan_dist.paths.chains")
    assert graph.has_edge("tsotan_dist.commands.launch", "coordinator.journal")      # a deferred import counts
    assert graph.number_of_edges() > 200


def test_there_is_no_import_cycle():
    assert cycles(import_graph()) == []


def test_no_library_module_imports_a_cli_module():
    assert cli_imports(import_graph()) == []


@pytest.mark.parametrize("source, planted, found", [
    ("tsotan_dist.paths.planner", "from .registry import make_planner", cycles),     # the circle there was
    ("tsotan_view.model", "from tsotan_dist.commands import agent", cli_imports),
])
def test_a_planted_violation_is_caught(source, planted, found, tmp_path):
    copy = tmp_path / project_modules()[source].name
    copy.write_text(f"{project_modules()[source].read_text(encoding='utf-8')}\n\ndef f():\n    {planted}\n",
                    encoding="utf-8")
    assert found(import_graph()) == [] and found(import_graph({source: copy})) != []
