"""Import layering: a lower floor of the pipeline must import without the heavy libraries of the floors above.

Each check runs in a fresh interpreter, since this one has long imported everything.
"""

import ast
import subprocess
import sys

import pytest

from conftest import ROOT

LIGHT = [
    # the reach check needs the arm: the commands that put an arm on a layout pass it in
    ("vkbd.layout", ["mujoco", "torch", "stable_baselines3"]),
    # the typing task: physics and tasks, no learning library (the SB3 view lives in vkbd.train.vec_env)
    ("vkbd.env.core", ["torch", "stable_baselines3"]),
    ("vkbd.env", ["torch", "stable_baselines3"]),
    ("vkbd.model.actuator", ["mujoco", "torch"]),
    # every `vkbd` command line builds the train command; TrainConfig (and the physics) load when it runs
    ("vkbd.train.cli", ["mujoco", "torch", "stable_baselines3"]),
]


@pytest.mark.parametrize("module, absent", LIGHT)
def test_module_imports_without_heavy_libraries(module, absent):
    code = (f"import sys, {module}; "
            f"print(' '.join(m for m in {absent!r} if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"import {module} loaded {proc.stdout.strip()}"



# The pipeline's floors, lowest first (vkbd/__init__.py). The command modules (`cli`, `__main__`) stand on
# all of them.
FLOORS = [
    {"vkbd", "vkbd.errors", "vkbd.files", "vkbd.paths", "vkbd.tables", "vkbd.metrics", "vkbd.provenance",
     "vkbd.cluster", "vkbd.intervals"},
    {"vkbd.layout"},
    {"vkbd.model"},
    {"vkbd.env", "vkbd.policy"},
    {"vkbd.train", "vkbd.simulate", "vkbd.lm"},
    {"vkbd.score", "vkbd.decode"},
    {"vkbd.sweep", "vkbd.tune", "vkbd.compare"},
]


def _module_name(path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Every vkbd module -> the vkbd modules it imports, at the top or inside a function, read from the source."""
    files = {_module_name(p): p for p in (ROOT / "vkbd").rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module.split(".")[0] == "vkbd":
                for alias in node.names:  # `from vkbd.x import y`: the module vkbd.x.y if there is one
                    sub = f"{node.module}.{alias.name}"
                    targets.add(sub if sub in files else node.module)
            elif isinstance(node, ast.Import):
                targets |= {a.name for a in node.names if a.name.split(".")[0] == "vkbd"}
        graph[name] = targets - {name}
    return graph


def floor_of(module: str) -> int:
    if module.split(".")[-1] in ("cli", "__main__"):
        return len(FLOORS)
    for level, packages in enumerate(FLOORS):
        if ".".join(module.split(".")[:2]) in packages:
            return level
    raise AssertionError(f"{module} stands on no floor: add its package to FLOORS")


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{m} -> {t}" for m, targets in graph.items() for t in targets if floor_of(t) > floor_of(m))


def find_circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle (its modules, the first repeated at the end), or None."""
    done: set[str] = set()

    def walk(module: str, path: list[str]) -> list[str] | None:
        if module in path:
            return path[path.index(module):] + [module]
        if module in done:
            return None
        for target in sorted(graph.get(module, ())):
            found = walk(target, path + [module])
            if found:
                return found
        done.add(module)
        return None

    return next((c for c in map(lambda m: walk(m, []), sorted(graph)) if c), None)


def test_no_module_imports_from_a_higher_floor():
    assert upward_imports(import_graph()) == []


def test_no_import_circle():
    circle = find_circle(import_graph())
    assert circle is None, " -> ".join(circle)


def test_the_checks_find_an_upward_import_and_a_circle():
    graph = import_graph()
    assert graph["vkbd.score.keystrokes"] >= {"vkbd.score.dataset"} and "vkbd.layout.io" in graph["vkbd.layout"]
    assert upward_imports({"vkbd.layout.io": {"vkbd.model.reach"}, "vkbd.layout.cli": {"vkbd.model.compile"}}) == \
        ["vkbd.layout.io -> vkbd.model.reach"]
    assert find_circle({"vkbd.score.readers": {"vkbd.score.keystrokes"},
                        "vkbd.score.keystrokes": {"vkbd.score.readers"}}) == \
        ["vkbd.score.keystrokes", "vkbd.score.readers", "vkbd.score.keystrokes"]


def test_loading_a_layout_loads_no_physics():
    code = ("import sys; from vkbd.layout import load_layout; load_layout('layouts/dudley2019-hex.json'); "
            "print('mujoco' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "False", proc.stderr
