"""The shape of the source tree: one home per concept, no ROS in the core, no import circle."""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "ros2_pkgs" / "agrefine" / "agrefine"
WIRE_TOPICS = CORE / "wire" / "topics.py"
SOURCES = sorted(p for d in ("ros2_pkgs", "sim") for p in (ROOT / d).rglob("*.py") if "egg-info" not in str(p))
PACKAGES = {"agrefine": CORE, "agrefine_sim": ROOT / "sim" / "agrefine_sim",
            "agrefine_ros": ROOT / "ros2_pkgs" / "agrefine_ros" / "agrefine_ros"}


def test_topic_names_are_spelled_only_in_the_wire_module():
    # Absolute and relative names (the wire's are relative); not the problem file's format tag.
    literal = re.compile(r"""["'](/?(building|plant)/|/?agrefine/(?!problem-\d))""")
    files = SOURCES + sorted((ROOT / "tests").rglob("*.py"))
    offenders = [str(p.relative_to(ROOT)) for p in files
                 if p not in (WIRE_TOPICS, ROOT / "tests" / "agrefine" / "test_wire.py", Path(__file__))
                 and literal.search(p.read_text())]
    assert len(files) > 50 and offenders == []


def test_the_core_and_the_plant_models_import_no_ros():
    ros = re.compile(r"^\s*(from|import)\s+(rclpy|std_msgs|rosgraph_msgs|diagnostic_msgs|sensor_msgs|agrefine_ros)\b",
                     re.M)
    files = [p for p in SOURCES if CORE in p.parents or (ROOT / "sim") in p.parents]
    assert len(files) > 20
    assert [str(p.relative_to(ROOT)) for p in files if ros.search(p.read_text())] == []


def _modules():
    """Every module of the three packages: dotted name -> path."""
    mods = {}
    for top, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = (top,) + path.relative_to(folder).with_suffix("").parts
            mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return mods


def import_graph(mods):
    """Module -> the project modules it imports (at any depth of its code, lazily or not), each with
    the packages above it that it runs; a module's own packages are not counted (they are being
    initialised when it runs)."""
    graph = {}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = package.split(".")[:len(package.split(".")) - node.level + 1] if node.level else []
                mod = ".".join(base + ([node.module] if node.module else []))
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            else:
                continue
            for target in targets:
                while target and target not in mods:
                    target = target.rpartition(".")[0]
                parts = target.split(".") if target else []
                for i in range(1, len(parts) + 1):
                    above = ".".join(parts[:i])
                    if above in mods and above != name and not name.startswith(above + "."):
                        deps.add(above)
        graph[name] = deps
    return graph


def circles(graph):
    """The strongly connected components of ``graph`` with more than one module (Tarjan)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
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
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_circle_finder_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circle():
    mods = _modules()
    graph = import_graph(mods)
    assert len(graph) > 80 and graph["agrefine.refinement"] >= {"agrefine.search", "agrefine.obligations"}
    assert circles(graph) == []


def test_the_core_top_level_separates_the_method_from_infrastructure():
    # The families of the method are packages with the interface they implement; infrastructure
    # (files, trust, the wire format) has its own packages.
    for family in ("reach", "search"):
        assert (CORE / family / "base.py").is_file() and (CORE / family / "__init__.py").is_file()
    for infrastructure in ("io", "trust", "wire"):
        assert (CORE / infrastructure / "__init__.py").is_file()
