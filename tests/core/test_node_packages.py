"""The node packages are thin and separate: each imports the core (torsion), the shared wiring
(torsion_ros), ROS libraries and itself, never another node package's modules."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NODE_PACKAGES = ("torsion_plant", "torsion_control", "torsion_rig_driver", "torsion_ros")


def _type_only(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:`` (annotations only: never executed)."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            out.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return out


def _imports(path: Path, *, run_time_only: bool = False):
    tree = ast.parse(path.read_text())
    skip = _type_only(tree) if run_time_only else set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def test_no_node_package_imports_another():
    seen = 0
    for pkg in NODE_PACKAGES:
        files = sorted((ROOT / pkg / pkg).glob("*.py"))
        assert files, pkg
        for f in files:
            for name in _imports(f):
                top = name.split(".")[0]
                assert top == pkg or top not in NODE_PACKAGES or top == "torsion_ros", \
                    f"{pkg}/{f.name} imports {name}"
                seen += 1
    assert seen > 20


def test_node_packages_declare_torsion_ros():
    """Every node package that imports torsion_ros says so in its package.xml (colcon orders builds by it)."""
    for pkg in NODE_PACKAGES[:-1]:
        uses = any(n.split(".")[0] == "torsion_ros" for f in (ROOT / pkg / pkg).glob("*.py") for n in _imports(f))
        assert uses, pkg
        assert "<exec_depend>torsion_ros</exec_depend>" in (ROOT / pkg / "package.xml").read_text(), pkg


def test_torsion_ros_holds_no_physics():
    """The shared wiring imports nothing from the core at run time but the Measurement type and two
    pieces of plumbing with no physics in them: the JSON writer of figures (torsion.jsonio) and the
    real-time scheduling request (torsion.sched), each with one home in the core. (Names imported
    under ``if TYPE_CHECKING:`` only annotate: they are never imported.)"""
    allowed = {"torsion.laws.base", "torsion.jsonio", "torsion.sched"}
    for f in (ROOT / "torsion_ros" / "torsion_ros").glob("*.py"):
        for name in _imports(f, run_time_only=True):
            if name.split(".")[0] == "torsion":
                assert name in allowed, f"torsion_ros/{f.name} imports {name}"


def test_torsion_ros_lazy_names_are_typed_as_they_load():
    """torsion_ros loads its names lazily (``_WHERE``: name -> module) and imports the same names under
    ``if TYPE_CHECKING:`` for mypy: the two lists say the same, name for name and module for module."""
    tree = ast.parse((ROOT / "torsion_ros" / "torsion_ros" / "__init__.py").read_text())
    where = next(ast.literal_eval(n.value) for n in tree.body
                 if isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "_WHERE" for t in n.targets))
    typed = {a.asname or a.name: node.module.removeprefix("torsion_ros.")
             for node in ast.walk(tree) if id(node) in _type_only(tree) and isinstance(node, ast.ImportFrom)
             for a in node.names}
    assert typed == where
