"""The package's import graph: no cycle, and a core that needs neither MuJoCo nor the scenes."""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "jaxsearch"
CORE = (
    "belief",
    "geometry",
    "known_map",
    "raycast",
    "region",
    "sensor",
    "planner",
    "viewtables",
    "world",
    "attention",
    "sim",
)
EDGE = ("jaxsearch.scenes", "jaxsearch.render", "jaxsearch.rendered", "jaxsearch.robot")


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Every jaxsearch module -> the jaxsearch modules it imports (anywhere in the file, so a
    deferred import inside a function counts too)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                base = node.module  # `from pkg import mod` depends on mod, else on base
                subs = [f"{base}.{a.name}" for a in node.names]
                targets = [t for t in subs if t in modules] or [base]
            else:
                continue
            deps |= {t for t in targets if t in modules and t != name}
        graph[name] = deps
    return graph


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    state: dict[str, int] = {}

    def visit(node, stack):
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack + [node, dep]))
            if dep not in state:
                visit(dep, stack + [node])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])


def test_the_core_imports_nothing_from_the_edge():
    graph = import_graph()
    core = [m for m in graph if m.count(".") and m.split(".")[1] in CORE]
    assert len(core) > 10
    seen, todo = set(), list(core)
    while todo:  # everything the core reaches, transitively
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph[m])
    bad = sorted(m for m in seen if m.startswith(EDGE))
    assert not bad, f"the core reaches {bad}"
    for path in PACKAGE.rglob("*.py"):
        if module_name(path) in seen:
            assert "mujoco" not in path.read_text(), path


def test_the_core_runs_where_mujoco_cannot_be_imported():
    """A search runs in a process where importing mujoco fails."""
    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "import jax, jaxsearch.sim as sim\n"
        "from jaxsearch.config import StaticConfig, Params\n"
        "from jaxsearch.world import build_world_from_grid\n"
        "import numpy as np\n"
        "occ = np.zeros((40, 30, 20), bool)\n"
        "cfg = StaticConfig(voxel_size_m=0.1, max_actions=5)\n"
        "w = build_world_from_grid(occ, np.zeros(3), 0.1, cfg, 'box')\n"
        "r = sim.run_episodes(jax.random.PRNGKey(0), w, cfg, Params(), 4)\n"
        "print('ok', int(r.actions.sum()) > 0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok True"


def test_every_package_curates_its_public_names_and_no_module_imports_a_private_one():
    for init in PACKAGE.rglob("__init__.py"):
        tree = ast.parse(init.read_text())
        names = [n.targets[0].id for n in tree.body if isinstance(n, ast.Assign)
                 and isinstance(n.targets[0], ast.Name)]  # fmt: skip
        assert "__all__" in names, init
    for path in list(PACKAGE.rglob("*.py")) + list((PACKAGE.parent / "experiments").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("jaxsearch"):
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private, f"{path.name} imports {private} from {node.module}"


# Host code whose ``@`` multiplies NumPy arrays (checks, scene loading, basis learning); a
# traced ``@`` on float32 runs in TF32 on a GPU (depth_map's did: issue 25's Table II robots
# never moved there), so traced code writes ``jnp.matmul(..., precision=...)``.
NUMPY_MATMUL_MODULES = {
    "attention/basis.py",
    "frame.py",
    "robot/bag_source.py",
    "robot/stereo.py",
    "scenes/mjcf.py",
    "sim/placement.py",
}
PRODUCTS = {"matmul", "einsum", "dot", "tensordot", "inner", "vdot", "dot_general"}


def test_every_traced_product_names_its_precision():
    """No ``@`` outside the NumPy host modules, and every jnp/lax product call names its
    ``precision`` (a GPU's default for float32 products is TF32: 10 mantissa bits)."""
    bare, unnamed = [], []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith("reference/"):  # the NumPy oracle
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult):
                if rel not in NUMPY_MATMUL_MODULES:
                    bare.append(f"{rel}:{node.lineno}")
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr in PRODUCTS
                and isinstance(node.func.value, ast.Name)
                and node.func.value.id in ("jnp", "lax")
                and not any(k.arg == "precision" for k in node.keywords)
            ):
                unnamed.append(f"{rel}:{node.lineno}")
    assert not bare, f"@ in traced code (use jnp.matmul with a precision): {bare}"
    assert not unnamed, f"products without a precision: {unnamed}"
