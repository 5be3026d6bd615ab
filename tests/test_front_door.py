"""The package's front door and its module structure (issue 12 item 2).

``import microtransit`` gives the README's API lazily; public names mean one thing; no
module imports, directly or through others, a module that imports it back.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import microtransit as mt

SRC = Path(mt.__file__).resolve().parent
SUBPACKAGES = ("zone", "demand", "dispatch", "control", "sim", "audit", "metrics",
               "experiments", "report")


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the package modules it imports anywhere (module level or inside a
    function), except under ``if TYPE_CHECKING:``. ``from a.b import c`` is an edge to
    ``a.b.c`` when that is a module, else to ``a.b``."""
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]

        def visit(node: ast.AST, name: str = name, package: str = package) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                    continue
                targets: list[str] = []
                if isinstance(child, ast.Import):
                    targets = [a.name for a in child.names]
                elif isinstance(child, ast.ImportFrom):
                    base = child.module or ""
                    if child.level:
                        up = package.split(".")[: len(package.split(".")) - child.level + 1]
                        base = ".".join(up + ([child.module] if child.module else []))
                    subs = [f"{base}.{a.name}" for a in child.names]
                    targets = [s if s in modules else base for s in subs]
                graph[name].update(t for t in targets if t in modules and t != name)
                visit(child)

        visit(ast.parse(path.read_text(encoding="utf-8")))
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_cycle_finder_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_modules() -> None:
    graph = import_graph(_modules())
    # the front door imports lazily from everything; nothing imports the front door back
    # except for __version__, so leave it out
    graph.pop("microtransit")
    for deps in graph.values():
        deps.discard("microtransit")
    assert cycles(graph) == []
    # the former cycle: the request model does not reach back into file reading
    assert "microtransit.demand.io" not in graph["microtransit.demand.model"]


def test_every_module_imports_in_a_fresh_interpreter() -> None:
    names = [m for m in _modules() if ".vendor" not in m]
    code = f"import importlib\nfor m in {names!r}:\n    importlib.import_module(m)\n"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_import_is_light_and_names_load_on_use() -> None:
    code = (
        "import sys\n"
        "import microtransit as mt\n"
        "heavy = ('matplotlib', 'highspy', 'pandas', 'scipy', 'folium', 'dask')\n"
        "loaded = [m for m in heavy if m in sys.modules]\n"
        "assert not loaded, loaded\n"
        "assert set(mt.__all__) <= set(dir(mt))\n"
        "mt.Scenario\n"
        "assert 'matplotlib' not in sys.modules and 'highspy' not in sys.modules\n"
        "import microtransit.sim\n"
        "assert mt.simulate is microtransit.sim.simulate\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_subpackages_are_attributes_right_after_import() -> None:
    # README "Python": mt.zone, mt.demand, ... work without importing them first
    code = (
        "import sys\n"
        "import microtransit as mt\n"
        "names = ('zone', 'demand', 'dispatch', 'control', 'sim', 'audit', 'metrics',\n"
        "         'experiments', 'report', 'paper')\n"
        "assert 'microtransit.report' not in sys.modules\n"
        "for n in names:\n"
        "    assert getattr(mt, n) is sys.modules['microtransit.' + n], n\n"
        "    assert n in dir(mt)\n"
        "assert mt.zone.load_zone is mt.load_zone\n"
        "assert mt.demand.load_demand is mt.load_demand\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_front_door_names_are_the_subpackages_objects() -> None:
    from microtransit import config, errors, experiments, report, sim, zone
    from microtransit import demand as dem

    assert mt.Scenario is config.Scenario
    assert mt.DispatchParams is config.DispatchParams
    assert mt.load_zone is zone.load_zone
    assert mt.load_demand is dem.load_demand
    assert mt.read_requests is dem.read_requests
    assert mt.simulate is sim.simulate
    assert mt.run_scenario is sim.run_scenario
    assert mt.RunResult is sim.RunResult
    assert mt.run_sweep is experiments.run_sweep
    assert mt.paper_grid is experiments.paper_grid
    assert mt.plan_fleets is experiments.plan_fleets
    assert mt.build_report is report.build_report
    assert mt.InputError is errors.InputError
    for name in mt.__all__:
        assert getattr(mt, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'simulate_day'"):
        _ = mt.simulate_day


def test_a_public_name_means_one_thing() -> None:
    """Across the front door and every subpackage's ``__all__``, one name is one object."""
    seen: dict[str, tuple[str, object]] = {}
    clashes = []
    for pkg in ("microtransit", *(f"microtransit.{s}" for s in SUBPACKAGES)):
        module = importlib.import_module(pkg)
        for name in module.__all__:
            obj = getattr(module, name)
            if name in seen and seen[name][1] is not obj:
                clashes.append((name, seen[name][0], pkg))
            seen.setdefault(name, (pkg, obj))
    assert clashes == []


def test_array_aliases_are_defined_once() -> None:
    defined = [str(p.relative_to(SRC)) for p in SRC.rglob("*.py")
               if any(line.startswith(("FloatArray =", "IntArray =", "BoolArray ="))
                      for line in p.read_text(encoding="utf-8").splitlines())]
    assert defined == ["_types.py"]
