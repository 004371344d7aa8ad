"""The package's layout rules (docs/design.md section 10), checked on its import graph.

Every ``import`` statement of every module (module level and inside functions) is read with
``ast``; the graph between the project's own modules must have no cycle, the pure cores must
import neither Zenoh nor a process shell nor the orchestration, and a role's shell is the
``process`` module of its role's folder.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import dfcoa_net

# the pure cores: no Zenoh, no shell, no orchestration, no run-directory I/O
CORE = ("dfcoa_net.geometry", "dfcoa_net.state", "dfcoa_net.config", "dfcoa_net.maps",
        "dfcoa_net.recording", "dfcoa_net.planning", "dfcoa_net.control",
        "dfcoa_net.localization", "dfcoa_net.metrics", "dfcoa_net.world.sim",
        "dfcoa_net.world.kinematics", "dfcoa_net.world.lidar", "dfcoa_net.world.odometry",
        "dfcoa_net.world.commands", "dfcoa_net.agents.core", "dfcoa_net.agents.pairing",
        "dfcoa_net.leader.core", "dfcoa_net.fleet", "dfcoa_net.engine")
# the algorithm cores may not even import the world package (shared geometry is its own module)
ALGORITHMS = ("dfcoa_net.planning", "dfcoa_net.control", "dfcoa_net.localization",
              "dfcoa_net.metrics", "dfcoa_net.geometry", "dfcoa_net.state")
SHELL_OR_OPS = ("zenoh", "dfcoa_net.net.session", "dfcoa_net.net.scaffold", "dfcoa_net.ops",
                "dfcoa_net.cli", "dfcoa_net.rundir")
ROLES = ("agents", "world", "leader", "recorder", "router", "viewer")


def _modules() -> dict[str, Path]:
    """Every module of the installed package; the role folders are packages of their own
    (installed as ``dfcoa_net.<role>``), so each is walked from its own path."""
    out = {"dfcoa_net": Path(dfcoa_net.__file__)}
    roots = [("dfcoa_net", dfcoa_net)] + [
        (f"dfcoa_net.{r}", importlib.import_module(f"dfcoa_net.{r}")) for r in ROLES]
    for prefix, pkg in roots:
        out[prefix] = Path(pkg.__file__)
        for info in pkgutil.walk_packages(pkg.__path__, prefix + "."):
            spec = info.module_finder.find_spec(info.name)
            if spec is not None and spec.origin and spec.origin.endswith(".py"):
                out[info.name] = Path(spec.origin)
    return out


def _type_only(tree: ast.Module) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:`` (no run-time dependency)."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            out.update(id(n) for b in node.body for n in ast.walk(b))
    return out


def _imports(name: str, path: Path) -> set[str]:
    found: set[str] = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    skip = _type_only(tree)
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in _imports(m, p) if i in mods and i != m} for m, p in mods.items()}


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_the_walk_finds_the_whole_package():
    mods = _modules()
    assert {"dfcoa_net.agents.process", "dfcoa_net.world.process", "dfcoa_net.leader.process",
            "dfcoa_net.recorder.process", "dfcoa_net.router.process",
            "dfcoa_net.ops.supervisor", "dfcoa_net.net.scaffold"} <= set(mods)
    assert len(mods) > 60


def test_no_import_cycle():
    graph = _graph()
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            # a package's __init__ importing its own submodules is not a cycle of code
            if n.startswith(m + "."):
                continue
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_cores_import_no_zenoh_shell_or_orchestration():
    mods = _modules()
    bad = []
    for name, path in mods.items():
        if not _within(name, CORE):
            continue
        for imp in _imports(name, path):
            if _within(imp, SHELL_OR_OPS) or imp.endswith(".process"):
                bad.append(f"{name} imports {imp}")
            if _within(name, ALGORITHMS) and _within(imp, ("dfcoa_net.world",
                                                           "dfcoa_net.agents",
                                                           "dfcoa_net.leader")):
                bad.append(f"{name} imports {imp}")
    assert bad == []


def test_every_role_shell_is_process_py_in_its_folder():
    mods = _modules()
    shells = sorted(m for m, p in mods.items() if "zenoh" in _imports(m, p)
                    or "dfcoa_net.net.scaffold" in _imports(m, p))
    roles = [m for m in shells if _within(m, tuple(f"dfcoa_net.{r}" for r in ROLES))]
    assert roles == sorted(f"dfcoa_net.{r}.process" for r in ROLES)
    # zenoh itself is touched only by the session wrapper (and the scaffold built on it)
    direct = sorted(m for m, p in mods.items() if "zenoh" in _imports(m, p))
    assert direct == ["dfcoa_net.net.session"]


# the one exception: every configuration model lives in one module (docs/design.md section 10)
LONGER = {"dfcoa_net.config": 700}


def test_modules_read_in_one_sitting():
    long = {m: n for m, p in _modules().items()
            if (n := len(p.read_text().splitlines())) > LONGER.get(m, 420)}
    assert long == {}
