"""The package's layering: no import cycles between subpackages, and the world model never
imports a policy (policies read the world, never the other way)."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import r2f

ROOT = Path(r2f.__file__).parent


def _package_of(module: str) -> str:
    """``r2f.world.model`` -> ``world``; top-level modules (``r2f.agent``) are their own unit."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _imports() -> dict[str, set[str]]:
    """Module name -> the r2f modules it imports (every import statement, lazy ones included)."""
    out: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        name = ".".join(p for p in rel.parts if p != "__init__")
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                if node.module.startswith("r2f"):
                    found.add(node.module)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names if a.name.startswith("r2f"))
        out[name] = found
    return out


def _package_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = defaultdict(set)
    for module, deps in _imports().items():
        src = _package_of(module)
        for dep in deps:
            dst = _package_of(dep)
            if dst not in (src, "r2f"):
                graph[src].add(dst)
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        colour[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if colour.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if colour.get(nxt) is None:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        colour[node] = 2
        return None

    for node in sorted(graph):
        if colour.get(node) is None:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": {"c"}}) is None


def test_no_import_cycles_between_packages() -> None:
    graph = _package_graph()
    assert "world" in graph and "policy" in graph  # the graph was actually read
    assert _find_cycle(graph) is None, _find_cycle(graph)


def test_world_does_not_import_policy() -> None:
    offenders = {
        m: sorted(d for d in deps if _package_of(d) == "policy")
        for m, deps in _imports().items()
        if _package_of(m) == "world"
    }
    assert not {m: d for m, d in offenders.items() if d}


def test_runtime_modules_do_not_import_tools_or_testing() -> None:
    """Installers (r2f.tools) and test fixtures (r2f.testing) are never imported by run-time
    code, not even lazily inside a function: every import statement counts."""
    for package in ("tools", "testing"):
        offenders = {
            m: sorted(d for d in deps if _package_of(d) == package)
            for m, deps in _imports().items()
            if _package_of(m) != package
        }
        assert not {m: d for m, d in offenders.items() if d}, package


def test_the_import_scan_sees_lazy_imports() -> None:
    """The scan behind the rule above reads imports inside functions (the r2f.testing fixtures
    themselves import run-time modules lazily)."""
    assert "r2f.perception.naradio" in _imports()["r2f.testing.radio"]


POLICY_PARTS = (
    "r2f.policy.types",
    "r2f.policy.goals",
    "r2f.policy.candidates",
    "r2f.policy.explore",
    "r2f.policy.approach",
    "r2f.policy.final_leg",
    "r2f.policy.recovery",
    "r2f.policy.target_check",
    "r2f.policy.state_machine",
)
"""The state machine and its mode handlers: composed by the policies, knowing none of them."""


def test_policy_parts_know_no_policy_and_no_caller() -> None:
    """The state machine and its handlers import neither a goal strategy or check of a particular
    policy (R2F, the baselines, R2F-VLN, the registry) nor the layers that run policies (agent,
    experiment, evaluation, CLI); the machine itself is the only module importing the handlers."""
    imports = _imports()
    assert all(m in imports for m in POLICY_PARTS)  # every part was read
    policies = {
        "r2f.policy.r2f_policy",
        "r2f.policy.baselines",
        "r2f.policy.landmark_check",
        "r2f.policy.registry",
    }
    callers = ("r2f.agent", "r2f.experiment", "r2f.cli", "r2f.eval", "r2f.demo", "r2f.viz")
    offenders = {
        m: sorted(d for d in imports[m] if d in policies or d.startswith(callers)) for m in POLICY_PARTS
    }
    assert not {m: d for m, d in offenders.items() if d}
    handlers = {"r2f.policy.explore", "r2f.policy.approach", "r2f.policy.recovery", "r2f.policy.candidates"}
    users = {m for m, deps in _imports().items() if deps & handlers and m.startswith("r2f.")}
    assert users == {"r2f.policy.state_machine"}, users
