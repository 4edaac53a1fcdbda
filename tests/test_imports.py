"""The layer rules of pipeline/README.md, checked on every module's imports."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# package prefix -> prefixes of ours it may import
ALLOWED = {
    "pipeline.config": ("pipeline.config",),
    "pipeline.utils": (),
    "pipeline.geometry": (),
    "pipeline.data": ("pipeline.geometry", "pipeline.utils", "pipeline.config", "pipeline.data"),
    "pipeline.models": ("pipeline.geometry", "pipeline.utils", "pipeline.config", "pipeline.models"),
    "pipeline.losses": ("pipeline.geometry", "pipeline.utils", "pipeline.config", "pipeline.losses"),
    "pipeline.synthetic": (
        "pipeline.geometry",
        "pipeline.utils",
        "pipeline.config",
        "pipeline.data",
        "pipeline.synthetic",
    ),
    "pipeline.translation": ("pipeline",),
    "pipeline.train": ("pipeline",),
    "pipeline.evaluation": ("pipeline",),
    "stages": ("pipeline", "stages"),
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return [n for n in names if n.split(".")[0] in ("pipeline", "stages")]


def _layer(module: str) -> str | None:
    for prefix in sorted(ALLOWED, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return prefix
    return None


def test_every_module_respects_the_layer_rules():
    files = sorted((REPO / "pipeline").rglob("*.py")) + sorted((REPO / "stages").rglob("*.py"))
    assert len(files) > 10
    violations = []
    for path in files:
        module = _module_name(path)
        layer = _layer(module)
        if module == "pipeline":
            continue
        assert layer is not None, f"{module} is in no layer of pipeline/README.md; add it there and here"
        for imported in _imports(path):
            ok = any(imported == p or imported.startswith(p + ".") for p in ALLOWED[layer])
            if not ok:
                violations.append(f"{module} imports {imported}")
    assert not violations, "\n".join(violations)


def test_the_scan_catches_a_violation(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from pipeline.synthetic import world\nimport os\n")
    assert _imports(bad) == ["pipeline.synthetic"]
    assert not any("pipeline.synthetic".startswith(p) for p in ALLOWED["pipeline.geometry"])
