"""The package's layout rules (docs/ARCHITECTURE.md), read from the modules' own imports (ast, nothing is imported).

- No import cycles between modules (imports at any depth count, lazy ones included).
- Each part imports only parts below it in `LAYERS` (and itself); `reference` imports nothing else of pgmj.
- No module reaches another module's private names (``from other import _name``, ``other._name``,
  ``obj._name`` on another module's object); the private names of other libraries that pgmj reaches on
  purpose are listed in `THIRD_PARTY_PRIVATE`, each with its reason.
- Importing a module does no work: module level holds definitions and the calls in `IMPORT_TIME_CALLS`;
  no ``os.environ`` writes, signal handlers only in the CLI, no ``matplotlib.use``, no GL probe, no
  module-level progress-bar position.
"""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "pgmj"

# Lowest first. A part is a subpackage (pgmj/NAME/) or a top-level module (pgmj/NAME.py).
LAYERS = (
    ("reference",),  # the equations pgmj is checked against: nothing else of pgmj
    ("rendering",),  # GL backend, renderer, ghost
    ("tasks",),  # dm_control domains and the Gymnasium ids
    ("drivers",),  # the classical drivers (race and lane) and the one lap driver
    ("agents",),  # one algorithm a file
    ("training",),  # config, loop, policy files, run files, evaluation, statistics, the process pool
    ("scripted",),  # scripted controllers (LQR, swing-up, figure of eight, lane keeper)
    ("video",),  # the video export: recorder, writer, ``pgmj video``
    ("checks",),  # validation against the references
    ("study",),  # the study and its report
    ("doctor", "analogy", "race_command"),  # the commands over the study: pgmj doctor, pgmj analogy, pgmj race
    ("cli",),
)
RANK = {part: rank for rank, parts in enumerate(LAYERS) for part in parts}


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(relative.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


MODULES = dict(_modules())


def _part(module: str) -> str | None:
    pieces = module.split(".")
    return pieces[1] if len(pieces) > 1 else None


def _resolve(module: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    is_package = MODULES[module].name == "__init__.py"
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str):
    """(imported pgmj module, line) pairs, at any depth in the file."""
    tree = ast.parse(MODULES[module].read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node)
            names = [f"{target}.{alias.name}" if f"{target}.{alias.name}" in MODULES else target
                     for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name.startswith("pgmj") and name != module:
                yield name, node.lineno


GRAPH = {module: sorted({name for name, _ in _imports(module)}) for module in MODULES}


def test_every_part_has_a_layer():
    unknown = sorted({_part(m) for m in MODULES if _part(m) and _part(m) not in RANK})
    assert not unknown, f"parts without a layer in LAYERS: {unknown}"


def test_no_import_cycles():
    state, cycles = {}, []

    def visit(module, stack):
        state[module] = "open"
        for child in GRAPH[module]:
            if child == "pgmj":  # the package's __init__: imported by every module's parent lookup
                continue
            if state.get(child) == "open":
                cycles.append(stack[stack.index(child):] + [child])
            elif child not in state:
                visit(child, stack + [child])
        state[module] = "done"

    for module in MODULES:
        if module not in state:
            visit(module, [module])
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_each_part_imports_only_parts_below_it():
    violations = []
    for module in MODULES:
        part = _part(module)
        if part is None:
            continue
        for name, line in _imports(module):
            other = _part(name)
            if other is None or other == part:
                continue
            if RANK[other] >= RANK[part]:
                violations.append(f"{MODULES[module].relative_to(PACKAGE.parent)}:{line} ({part}) imports {name} "
                                  f"({other})")
    assert not violations, "\n".join(violations)


def test_reference_imports_nothing_else_of_pgmj():
    for module in MODULES:
        if _part(module) == "reference":
            outside = [name for name, _ in _imports(module) if _part(name) != "reference"]
            assert not outside, f"{module} imports {outside}"


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _own_names(tree) -> set:
    """Every name a module defines or assigns (functions, classes, variables, arguments, self.attributes)."""
    own = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            own.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
        elif isinstance(node, ast.arg):
            own.add(node.arg)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            own.add(node.attr)
        elif isinstance(node, ast.keyword) and node.arg:
            own.add(node.arg)  # e.g. parser.set_defaults(_run=...): the module's own attribute
    return own


# Private names of other libraries that pgmj reaches on purpose, each with its reason (module, attribute).
THIRD_PARTY_PRIVATE = {
    ("pgmj.rendering.backend", "_no_renderer"),  # dm_control._render: point an imported dm_control at a backend
    ("pgmj.rendering.contexts", "_terminate_display"),  # mujoco.egl's exit hook, unregistered (see its doc)
    ("pgmj.rendering.contexts", "_register_atexit"),  # threading: free GL contexts before thread pools stop
    ("pgmj.rendering.contexts", "_free_unconditionally"),  # dm_control's GL context, freed at exit
    ("pgmj.training.train_command", "_optionals"),  # argparse: --help replaced by the agent-aware one
    ("pgmj.tasks.views", "_replace"),  # a namedtuple's public copy method (dm_env.TimeStep)
} | {("pgmj.agents.optim", name) for name in (  # torch's fused multi-tensor ops (Adam, batched)
    "_foreach_mul_", "_foreach_addcmul_", "_foreach_sqrt", "_foreach_add_", "_foreach_mul", "_foreach_div_",
    "_foreach_sub_", "_foreach_lerp_")}


def test_no_module_reaches_another_modules_private_names():
    """No ``from other import _name``, no ``other_module._name``, and no ``obj._name`` on an object of another
    module (``self._name`` and names the module itself defines are its own)."""
    violations = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text())
        own = _own_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                target = _resolve(module, node)
                for alias in node.names:
                    if target.startswith("pgmj") and _private(alias.name) and target != module:
                        violations.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} imports "
                                          f"{target}.{alias.name}")
            elif isinstance(node, ast.Attribute) and _private(node.attr):
                if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                    continue
                if node.attr in own or (module, node.attr) in THIRD_PARTY_PRIVATE:
                    continue
                violations.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} uses {ast.unparse(node)}")
    assert not violations, "\n".join(violations)


@pytest.mark.parametrize("call", ["signal.signal", "matplotlib.use", "choose_gl_backend", "ensure_gl_backend"])
def test_no_process_wide_work_at_module_level(call):
    """Handlers, backends and probes are installed by the CLI or at first use, never on import."""
    offenders = []
    for module, path in MODULES.items():
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
                if ast.unparse(node.value.func).endswith(call):
                    offenders.append(f"{module}:{node.lineno}")
    assert not offenders, offenders


def test_signal_handlers_only_in_the_cli():
    users = [module for module, path in MODULES.items() if "signal.signal(" in path.read_text()]
    assert set(users) <= {"pgmj.cli"}, users


def test_matplotlib_backend_is_chosen_only_in_the_cli():
    users = [module for module, path in MODULES.items() if "matplotlib.use(" in path.read_text()]
    assert set(users) <= {"pgmj.cli"}, users


# The only calls a module makes when it is imported, each with its reason (module, call).
IMPORT_TIME_CALLS = {
    # dm_control and mujoco read MUJOCO_GL once, at their import: dm_control without GLFW on a headless machine.
    # No probe, and os.environ ends as it began (pgmj.rendering.backend).
    ("pgmj.tasks.base", "gl_backend.prefer_headless()"),
    # `import pgmj` registers the Gymnasium ids: one registry entry an id, nothing is built.
    ("pgmj.tasks.gym_ids", "register_all()"),
    # pgmj's own hook list, run at the first render (frees GL contexts in order at exit).
    ("pgmj.rendering.contexts", "gl_backend.on_first_ensure(_register_thread_shutdown_hook)"),
}


def test_importing_does_no_work():
    """Module level holds definitions; the few calls made at import are listed in IMPORT_TIME_CALLS, and none
    writes ``os.environ``."""
    found = []
    for module, path in MODULES.items():
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
                if (module, ast.unparse(node)) not in IMPORT_TIME_CALLS:
                    found.append(f"{module}:{node.lineno} {ast.unparse(node)}")
            elif isinstance(node, (ast.Assign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                if any("environ" in ast.unparse(target) for target in targets):
                    found.append(f"{module}:{node.lineno} writes os.environ")
            elif isinstance(node, (ast.If, ast.Try, ast.With, ast.For, ast.While)):
                if not (isinstance(node, ast.If) and ast.unparse(node.test) == "__name__ == '__main__'"):
                    found.append(f"{module}:{node.lineno} runs a block at import")
    assert not found, "\n".join(found)


def test_no_module_level_progress_bar_position():
    """A pool worker's bar line is passed to the run (`pgmj.training.pool`), not kept in a module global."""
    offenders = [module for module, path in MODULES.items()
                 for node in ast.walk(ast.parse(path.read_text()))
                 if isinstance(node, ast.Global) and any("POSITION" in name.upper() for name in node.names)]
    assert not offenders, offenders
