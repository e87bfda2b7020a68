"""The import graph: no circles, the physics below the application, no private names across modules."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("sepjax", "optimize")

# The layers, by prefix: the physics core is sepjax/ itself; the outputs are
# sepjax/output/ (and optimize's figures); optimize's design search sits above
# them; the commands (sepjax/commands/, optimize.cli) sit on top.
CORE, OUTPUT, DESIGN, COMMAND = "core", "output", "design", "command"
MAY_IMPORT = {
    CORE: {CORE},
    OUTPUT: {CORE, OUTPUT},
    DESIGN: {CORE, OUTPUT, DESIGN},
    COMMAND: {CORE, OUTPUT, DESIGN, COMMAND},
}


def layer(module: str) -> str:
    if module.startswith("sepjax.commands") or module.endswith(".__main__"):
        return COMMAND
    if module == "optimize.cli" or module.startswith("optimize.cli."):
        return COMMAND
    if module.startswith("sepjax.output") or module == "optimize.plots":
        return OUTPUT
    if module.startswith("optimize"):
        return DESIGN
    return CORE


def modules():
    """(dotted name, syntax tree) of every module of the two packages, subpackages included."""
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            yield name, ast.parse(path.read_text())


def type_only(tree) -> set[int]:
    """ids of the nodes under ``if TYPE_CHECKING:``: imports for annotations, never run."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test) in (
            "TYPE_CHECKING",
            "typing.TYPE_CHECKING",
        ):
            out |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return out


def imports(tree):
    """(module, names) of every import that runs, at any depth (lazy imports included)."""
    skip = type_only(tree)
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module, [a.name for a in node.names]


def project_aliases(tree) -> set[str]:
    """Names a module binds to sepjax/optimize modules or their members (the
    standard library's own underscore names, such as os._exit, are public API)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PACKAGES:
            names |= {a.asname or a.name for a in node.names}
        elif isinstance(node, ast.Import):
            names |= {
                (a.asname or a.name).split(".")[0]
                for a in node.names
                if a.name.split(".")[0] in PACKAGES
            }
    return names


def graph():
    mods = dict(modules())
    edges = {m: set() for m in mods}
    private = []
    for m, tree in mods.items():
        for target, names in imports(tree):
            for n in names:
                full = f"{target}.{n}"
                if full in mods:
                    edges[m].add(full)
                elif target in mods:
                    edges[m].add(target)
                    if n.startswith("_") and not n.startswith("__"):
                        private.append(f"{m} imports {target}.{n}")
            if not names and target in mods:
                edges[m].add(target)
        ours = project_aliases(tree)
        for node in ast.walk(tree):  # module.attribute uses of a private name
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                if isinstance(node.value, ast.Name) and node.value.id in ours:
                    private.append(f"{m} uses {node.value.id}.{node.attr}")
    for m in edges:
        edges[m].discard(m)
        edges[m] = {e for e in edges[m] if e not in PACKAGES}
    return edges, private


def test_the_import_graph_has_no_circles():
    edges, _ = graph()
    state = {}
    cycles = []

    def visit(m, path):
        state[m] = "open"
        for e in sorted(edges[m]):
            if state.get(e) == "open":
                cycles.append(" -> ".join([*path[path.index(e) :], e]))
            elif e not in state:
                visit(e, [*path, e])
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert not cycles


def test_every_module_imports_only_its_own_layer_or_those_below():
    edges, _ = graph()
    bad = {m: sorted(e for e in edges[m] if layer(e) not in MAY_IMPORT[layer(m)]) for m in edges}
    assert not {m: e for m, e in bad.items() if e}


def test_sepjax_never_imports_optimize():
    edges, _ = graph()
    assert not {
        m: sorted(e for e in edges[m] if e.startswith("optimize"))
        for m in edges
        if m.startswith("sepjax") and any(e.startswith("optimize") for e in edges[m])
    }


def test_the_rule_sees_every_module_of_every_layer():
    """A module in a new folder is not missed: each layer has the modules the tree shows."""
    mods, _ = graph()
    files = {p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    assert len(mods) == len(files)
    assert layer("sepjax.forces") == CORE and layer("sepjax.commands.sweep") == COMMAND
    assert layer("sepjax.output.plots") == OUTPUT and layer("optimize.graded") == DESIGN
    assert {layer(m) for m in mods} == {CORE, OUTPUT, DESIGN, COMMAND}


NAMEDTUPLE_API = ("._replace", "._fields", "._asdict", "._make")


def outside_uses():
    """Private names of sepjax/optimize modules used by the tests, benchmarks and tools."""
    found = []
    for folder in ("tests", "benchmarks", "tools"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            tree = ast.parse(path.read_text())
            aliases = set()
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.ImportFrom)
                    and (node.module or "").split(".")[0] in PACKAGES
                ):
                    for a in node.names:
                        if a.name.startswith("_") and not a.name.startswith("__"):
                            found.append(f"{path.name} imports {node.module}.{a.name}")
                        aliases.add(a.asname or a.name)
                elif isinstance(node, ast.Import):
                    aliases |= {
                        a.asname or a.name for a in node.names if a.name.split(".")[0] in PACKAGES
                    }
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.Attribute)
                    and isinstance(node.value, ast.Name)
                    and node.value.id in aliases
                    and node.attr.startswith("_")
                    and not node.attr.startswith("__")
                ):
                    found.append(f"{path.name} uses {node.value.id}.{node.attr}")
    return found


def test_no_private_name_is_used_outside_its_module():
    _, private = graph()
    private += outside_uses()
    assert [p for p in private if not p.endswith(NAMEDTUPLE_API)] == []


LONG_MODULE = 420  # lines; "about 400" in the house rules


def test_a_long_module_says_why_in_its_docstring():
    """A module past LONG_MODULE lines states its reason in a "Size (...)" paragraph."""
    silent = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            text = path.read_text()
            doc = ast.get_docstring(ast.parse(text)) or ""
            if text.count("\n") > LONG_MODULE and "Size (" not in doc:
                silent.append(f"{path.relative_to(ROOT)} ({text.count(chr(10))} lines)")
    assert silent == []
