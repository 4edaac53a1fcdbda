"""The layer rules of pipeline/README.md, checked on every module's imports (lazy imports inside functions
included), and no import cycle inside a package whose README promises one-way imports (pipeline.config)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# package prefix -> prefixes of ours it may import (besides itself)
ALLOWED = {
    "pipeline.config": (),
    "pipeline.utils": (),
    "pipeline.geometry": (),
    "pipeline.data": ("pipeline.geometry", "pipeline.utils", "pipeline.config"),
    "pipeline.models": ("pipeline.geometry", "pipeline.utils", "pipeline.config"),
    "pipeline.losses": ("pipeline.geometry", "pipeline.utils", "pipeline.config"),
    "pipeline.synthetic": ("pipeline.geometry", "pipeline.utils", "pipeline.config", "pipeline.data"),
    "pipeline.translation": (
        "pipeline.geometry", "pipeline.utils", "pipeline.config", "pipeline.data", "pipeline.models",
    ),
    # training and evaluation both build on the layers below; neither imports the other
    "pipeline.train": (
        "pipeline.geometry", "pipeline.utils", "pipeline.config", "pipeline.data", "pipeline.models",
        "pipeline.losses",
    ),
    "pipeline.evaluation": (
        "pipeline.geometry", "pipeline.utils", "pipeline.config", "pipeline.data", "pipeline.models",
    ),
    "stages": ("pipeline",),
}


def _module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[str]:
    """Every module of ours that ``path`` imports, at any depth (function-level imports too)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from pipeline.config import loader` imports the module pipeline.config.loader; for a
            # class or function, _resolve maps the name back to its module
            names += [f"{node.module}.{a.name}" for a in node.names]
    return [n for n in names if n.split(".")[0] in ("pipeline", "stages")]


def _layer(module: str) -> str | None:
    for prefix in sorted(ALLOWED, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return prefix
    return None


def _sources(root: Path) -> list[Path]:
    return sorted((root / "pipeline").rglob("*.py")) + sorted((root / "stages").rglob("*.py"))


def _known_modules(root: Path) -> set[str]:
    return {_module_name(p, root) for p in _sources(root)}


def _resolve(name: str, known: set[str]) -> str | None:
    """The module an imported name denotes: itself if it is one, else its nearest enclosing module
    (``pipeline.config.X`` for a class X re-exported by ``pipeline/config/__init__.py``)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def layer_violations(root: Path) -> list[str]:
    known = _known_modules(root)
    out = []
    for path in _sources(root):
        module = _module_name(path, root)
        if module == "pipeline":
            continue
        layer = _layer(module)
        if layer is None:
            out.append(f"{module} is in no layer of pipeline/README.md; add it there and to ALLOWED")
            continue
        for name in _imports(path):
            imported = _resolve(name, known)
            if imported is None or imported == "pipeline" or _layer(imported) == layer:
                continue
            if not any(imported == p or imported.startswith(p + ".") for p in ALLOWED[layer]):
                out.append(f"{module} imports {imported}")
    return sorted(set(out))


def import_cycles(root: Path, package: str) -> list[list[str]]:
    """Cycles among the modules of ``package`` (a module importing the package's __init__ counts as
    importing every module it re-exports)."""
    modules = {}
    for path in sorted((root / Path(*package.split("."))).rglob("*.py")):
        modules[_module_name(path, root)] = path
    graph = {m: set() for m in modules}
    for m, path in modules.items():
        for name in _imports(path):
            imported = _resolve(name, set(modules))
            if imported is not None and imported != m:
                graph[m].add(imported)
    # the package itself is an entry point, not a participant: drop edges into __init__
    for m in graph:
        graph[m].discard(package)
    cycles, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return cycles


def test_every_module_respects_the_layer_rules():
    assert len(_sources(REPO)) > 10
    violations = layer_violations(REPO)
    assert not violations, "\n".join(violations)


def test_no_import_cycle_inside_pipeline_config():
    assert import_cycles(REPO, "pipeline.config") == []


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in {"pipeline/__init__.py": "", "stages/__init__.py": "", **files}.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        for parent in p.relative_to(tmp_path).parents:
            init = tmp_path / parent / "__init__.py"
            if parent != Path(".") and not init.exists():
                init.write_text("")
        p.write_text(text)
    return tmp_path


def test_the_checker_catches_planted_violations(tmp_path):
    root = _plant(tmp_path, {
        "pipeline/geometry/warp.py": "import numpy\nfrom pipeline.utils import atomic\n",
        "pipeline/evaluation/inference.py": "def f():\n    from pipeline.train.state import read_model\n",
        "pipeline/models/net.py": "from pipeline import losses\n",
        "pipeline/train/loop.py": "from pipeline.evaluation import metrics\n",
        "pipeline/data/ok.py": "from pipeline.geometry import warp\nfrom pipeline.data import other\n",
        "pipeline/utils/atomic.py": "", "pipeline/train/state.py": "", "pipeline/data/other.py": "",
        "pipeline/losses/__init__.py": "", "pipeline/evaluation/metrics.py": "",
        "stages/cli.py": "from pipeline.train import loop\n",
    })
    assert layer_violations(root) == [
        "pipeline.evaluation.inference imports pipeline.train.state",
        "pipeline.geometry.warp imports pipeline.utils.atomic",
        "pipeline.models.net imports pipeline.losses",
        "pipeline.train.loop imports pipeline.evaluation.metrics",
    ]


def test_the_cycle_check_catches_a_lazy_cycle(tmp_path):
    root = _plant(tmp_path, {
        "pipeline/config/loader.py": "def load():\n    from pipeline.config.params import Params\n",
        "pipeline/config/params.py": "from pipeline.config.model import M\n",
        "pipeline/config/model.py": "from pipeline.config.loader import ConfigError\n",
    })
    cycles = import_cycles(root, "pipeline.config")
    assert cycles and set(cycles[0]) == {"pipeline.config.loader", "pipeline.config.params", "pipeline.config.model"}
