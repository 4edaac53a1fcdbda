"""`promptmono preview`: which stages a `dvc exp run -S ...` would re-run, on a small pipeline written here."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from pipeline.config.loader import apply_override
from pipeline.utils import dvc_plan as dp

ROOT = Path(__file__).resolve().parents[1]

PARAMS = {"prep": {"n": 1}, "model": {"gcpa": True, "size": 3}, "other": {"x": 1},
          "datasets": {"a": {"name": "alpha"}, "b": {"name": "beta"}}}
DVC_YAML = {"stages": {
    "index": {"cmd": "index raw", "always_changed": True, "deps": ["raw"], "outs": ["index.json"]},
    "prep": {"cmd": "prep", "deps": ["index.json", "code/prep.py"], "params": ["prep.n"], "outs": ["prep_out"]},
    "train": {"foreach": ["a", "b"], "do": {
        "cmd": "train ${item}", "deps": ["prep_out", "code/lib"], "params": ["model"], "outs": ["models/${item}"]}},
    "eval": {"foreach": "${datasets}", "do": {
        "cmd": "eval ${item.name} ${key}", "deps": ["models/${key}", "code/eval.py"], "params": ["other.x"],
        "metrics": [{"metrics/${key}.json": {"cache": False}}]}},
    "unrelated": {"cmd": "other", "deps": ["code/other.py"], "params": ["other.x"], "outs": ["other.out"]},
}}


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def _lock_entry(root: Path, spec: dp.StageSpec, params: dict) -> dict:
    def entry(path):
        p = root / path
        md5 = dp.tree_md5(dp.tree_listing(p, root, dp.ignore_spec(root))) if p.is_dir() else dp.file_md5(p)
        return {"path": path, "hash": "md5", "md5": md5}

    return {"cmd": spec.cmd, "deps": [entry(d) for d in spec.deps],
            "params": {"params.yaml": {k: dp.lookup(params, k) for _, k in spec.params}},
            "outs": [entry(o) for o in spec.outs]}


@pytest.fixture
def repo(tmp_path):
    """A repository whose every stage ran: its files, outputs and a lock that matches them."""
    for name in ("raw", "index.json", "code/prep.py", "code/lib/net.py", "code/lib/util.py", "code/eval.py",
                 "code/other.py", "prep_out/x", "models/a/m", "models/b/m", "metrics/a.json", "metrics/b.json",
                 "other.out"):
        _write(tmp_path / name, f"content of {name}\n")
    _write(tmp_path / ".dvcignore", "__pycache__/\n*.tmp\n")
    _write(tmp_path / "code/lib/__pycache__/net.pyc", "byte code")
    _write(tmp_path / "code/lib/.net.py.tmp", "a temporary")
    stages = dp.resolve_stages(DVC_YAML, PARAMS)
    lock = {"schema": "2.0", "stages": {n: _lock_entry(tmp_path, s, PARAMS) for n, s in stages.items()}}
    return tmp_path, lock


def _verdicts(root, lock, overrides=(), targets=()):
    params = json.loads(json.dumps(PARAMS))
    for o in overrides:
        apply_override(params, o)
    stages = dp.resolve_stages(DVC_YAML, params)
    return {v.stage: v for v in dp.plan(stages, lock, {"params.yaml": params}, root, list(targets))}


def test_foreach_expands_lists_and_mappings_with_item_and_key():
    stages = dp.resolve_stages(DVC_YAML, PARAMS)
    assert list(stages) == ["index", "prep", "train@a", "train@b", "eval@a", "eval@b", "unrelated"]
    assert stages["train@b"].cmd == "train b" and stages["train@b"].outs == ("models/b",)
    assert stages["eval@b"].cmd == "eval beta b" and stages["eval@b"].deps == ("models/b", "code/eval.py")
    assert stages["eval@a"].outs == ("metrics/a.json",) and stages["index"].always_changed
    assert dp.producers(stages)["eval@b"] == ("train@b",)


def test_dvc_tree_hash_matches_dvc_data():
    """Known answer: dvc_data's Tree.digest() of the listing {a.txt: bb, b/c.txt: aa}."""
    assert dp.tree_md5({"b/c.txt": "aa", "a.txt": "bb"}) == "6772aac8ab5c12e0caa500e824a3f498.dir"


def test_nothing_changed_leaves_only_the_always_changed_stage_and_its_dependants(repo):
    v = _verdicts(*repo)
    assert v["index"].verdict == dp.ALWAYS_CHANGED
    assert {v[n].verdict for n in ("prep", "train@a", "train@b", "eval@a", "eval@b")} == {dp.DEPENDS_ON_ALWAYS_CHANGED}
    assert v["unrelated"].verdict == dp.UNCHANGED


def test_a_param_override_changes_the_stages_that_declare_it_and_their_downstream(repo):
    v = _verdicts(*repo, overrides=["model.gcpa=false"])
    assert v["train@a"].verdict == v["train@b"].verdict == dp.CHANGED
    assert "param model.gcpa: true -> false" in v["train@a"].reasons
    assert v["eval@a"].verdict == v["eval@b"].verdict == dp.UPSTREAM_CHANGED
    assert v["prep"].verdict == dp.DEPENDS_ON_ALWAYS_CHANGED and v["unrelated"].verdict == dp.UNCHANGED
    assert _verdicts(*repo, overrides=["other.x=2"])["unrelated"].verdict == dp.CHANGED


def test_a_code_dep_change_is_detected_and_named(repo):
    root, lock = repo
    (root / "code/eval.py").write_text("changed\n")
    v = _verdicts(root, lock)
    assert v["eval@a"].verdict == dp.CHANGED and "dep code/eval.py changed (md5)" in v["eval@a"].reasons
    assert v["train@a"].verdict == dp.DEPENDS_ON_ALWAYS_CHANGED


def test_a_directory_dep_change_names_the_file_when_the_old_listing_is_cached(repo):
    root, lock = repo
    (root / "code/lib/__pycache__/net.pyc").write_text("other byte code")  # both ignored by .dvcignore
    (root / "code/lib/.net.py.tmp").write_text("another temporary")
    assert _verdicts(root, lock)["train@a"].verdict == dp.DEPENDS_ON_ALWAYS_CHANGED
    old = dp.tree_listing(root / "code/lib", root, dp.ignore_spec(root))
    (root / "code/lib/util.py").write_text("changed\n")
    assert "not in the cache" in _verdicts(root, lock)["train@a"].reasons[0]
    dir_md5 = dp.tree_md5(old)
    _write(root / ".dvc/cache/files/md5" / dir_md5[:2] / dir_md5[2:],
           json.dumps([{"md5": m, "relpath": r} for r, m in sorted(old.items())]))
    v = _verdicts(root, lock)
    assert v["train@a"].reasons[0] == "dep code/lib changed: util.py"
    assert v["eval@a"].verdict == dp.UPSTREAM_CHANGED


def test_targets_restrict_to_their_upstream_and_an_unknown_target_is_blamed(repo):
    v = _verdicts(*repo, overrides=["model.gcpa=false"], targets=["eval@a"])
    assert list(v) == ["index", "prep", "train@a", "eval@a"]
    assert set(_verdicts(*repo, targets=["train"])) == {"index", "prep", "train@a", "train@b"}
    with pytest.raises(dp.PlanError, match="did you mean 'eval@a'"):
        _verdicts(*repo, targets=["evl@a"])


def test_a_stage_missing_from_the_lock_or_its_outputs_is_reported(repo):
    root, lock = repo
    del lock["stages"]["unrelated"]
    (root / "models/a/m").unlink()
    (root / "models/a").rmdir()
    v = _verdicts(root, lock)
    assert v["unrelated"].verdict == dp.CHANGED and v["unrelated"].reasons == ("never run (not in dvc.lock)",)
    assert v["train@a"].verdict == dp.OUTPUTS_MISSING
    assert v["eval@a"].verdict == dp.DEPENDS_ON_ALWAYS_CHANGED  # same inputs, same outputs: not re-run for that


def test_the_real_dvc_yaml_resolves():
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    stages = dp.resolve_stages(yaml.safe_load((ROOT / "dvc.yaml").read_text()), params)
    assert {"evaluate@robotcar", "gan_train@nuscenes-rain", "pairs@nuscenes", "raw_index_robotcar"} <= set(stages)
    assert not any("${" in s.cmd or any("${" in p for p in s.deps + s.outs) for s in stages.values())
    upstream = dp.producers(stages)
    assert "train@robotcar" in upstream["evaluate@robotcar"]
    assert upstream["extract_robotcar"] == ("raw_index_robotcar",)


def test_the_command_blames_a_typo_and_previews_the_real_repository(monkeypatch):
    from stages.cli import app

    monkeypatch.chdir(ROOT)
    runner = CliRunner()
    typo = runner.invoke(app, ["preview", "-S", "model.gcpaa=false", "evaluate@robotcar"])
    assert typo.exit_code == 2 and "did you mean 'gcpa'" in typo.output
    ok = runner.invoke(app, ["preview", "-S", "model.gcpa=false", "--json", "evaluate@robotcar"])
    assert ok.exit_code == 0, ok.output
    verdicts = {v["stage"]: v for v in json.loads(ok.output)}
    assert verdicts["train@robotcar"]["verdict"] == dp.CHANGED
    assert "param model.gcpa: true -> false" in verdicts["train@robotcar"]["reasons"]
    assert verdicts["raw_index_robotcar"]["verdict"] in (dp.ALWAYS_CHANGED, dp.CHANGED)
    assert "evaluate@nuscenes" not in verdicts
