"""The plots page (`dvc plots show`): grouped charts from dvc.yaml's top-level plots, drawn by a page that carries
Vega inline and so renders with no internet (plots/page.html, .dvc/config plots.html_template)."""

import hashlib
import importlib.util
import json
import re
import shutil
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest
import torch
import yaml

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "plots" / "page.html"
NOTICE = REPO / "plots" / "NOTICE"
TEMPLATE_DIR = REPO / ".dvc" / "plots"
DEPTH_RUNS = ("robotcar", "nuscenes")
#: logged, deliberately not drawn: the velocity weight is the schedule params.yaml sets (loss.velocity_*)
NOT_PLOTTED = {"loss/velocity_weight"}
VENDORED = re.compile(r'<script data-vendored="([a-z-]+)@([^"]+)" data-sha256="([0-9a-f]{64})">(.*?)</script>', re.S)
REMOTE = re.compile(r"""\b(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", re.I)


def _top_level_plots() -> list:
    return yaml.safe_load((REPO / "dvc.yaml").read_text(encoding="utf8"))["plots"]


def _definitions() -> dict[str, dict]:
    """Plot id -> its properties ({} for a bare path)."""
    out = {}
    for entry in _top_level_plots():
        key, props = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
        out[key] = props or {}
    return out


def _sources(props: dict) -> dict[str, list[str]]:
    """file -> fields of a plot's ``y`` mapping."""
    y = props.get("y")
    return {f: [v] if isinstance(v, str) else list(v) for f, v in y.items()} if isinstance(y, dict) else {}


def _vendor_module():
    spec = importlib.util.spec_from_file_location("plots_vendor", REPO / "plots" / "vendor.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------------------------------
# The page renders offline
# --------------------------------------------------------------------------------------------------


def test_page_loads_no_remote_script_and_leaves_dvc_no_slot_for_its_cdn_tags():
    html = PAGE.read_text(encoding="utf8")
    tags = re.findall(r"<script\b[^>]*>", html)
    assert len(VENDORED.findall(html)) == 3 and not any(re.search(r"\bsrc\s*=", t) for t in tags), tags
    assert not REMOTE.search(html), REMOTE.search(html)
    assert "{scripts}" not in html  # DVC puts its <script src="https://cdn..."> tags at that placeholder
    assert html.count("{plot_divs}") == 1


def test_dvc_fills_the_page_with_the_chart_and_no_remote_script(tmp_path):
    from dvc_render import VegaRenderer, render_html

    points = [{"step": "0", "total": "1.5"}, {"step": "1", "total": "0.75"}]
    renderer = VegaRenderer(points, "train/total", x="step", y="total", title="Total loss")
    html = Path(render_html([renderer], tmp_path / "index.html", html_template=PAGE)).read_text(encoding="utf8")
    assert "vegaEmbed('#train_total'" in html and '"total": "0.75"' in html and "Total loss" in html
    assert not re.search(r"<script\b[^>]*\bsrc\s*=", html) and not REMOTE.search(html)


def test_vendored_bundles_are_the_published_builds_named_in_the_notice():
    blocks = VENDORED.findall(PAGE.read_text(encoding="utf8"))
    assert sorted(name for name, *_ in blocks) == ["vega", "vega-embed", "vega-lite"]
    notice = NOTICE.read_text(encoding="utf8")
    assert "BSD 3-Clause" in notice and "Redistribution and use in source and binary forms" in notice
    for name, version, sha, code in blocks:
        assert hashlib.sha256(code.encode("utf8")).hexdigest() == sha, name
        assert re.search(rf"^\s*{name}\s+{re.escape(version)}\s+\S+\s+sha256 {sha}$", notice, re.M), name
        assert f'"{version}"' in code, f"{name}: the build does not carry its version string"


def test_vendor_script_replaces_each_block_and_refuses_a_page_without_one():
    vendor = _vendor_module()
    bundle = vendor.Bundle("vega", "5.0.0", "BSD-3-Clause", "var vega = {};")
    page = '<head><script data-vendored="vega@4.0.0" data-sha256="00">old</script>\n{plot_divs}</head>'
    new = vendor.inline_bundles(page, [bundle])
    sha = hashlib.sha256(b"var vega = {};").hexdigest()
    block = f'<script data-vendored="vega@5.0.0" data-sha256="{sha}">var vega = {{}};</script>'
    assert new == f"<head>{block}\n{{plot_divs}}</head>"
    with pytest.raises(ValueError, match="vega-lite"):
        vendor.inline_bundles(page, [vendor.Bundle("vega-lite", "5.0.0", "BSD-3-Clause", "x")])


def test_dvc_config_points_at_the_page():
    from dvc.repo import Repo

    with Repo(str(REPO)) as repo:
        template = repo.config["plots"]["html_template"]
    assert (REPO / ".dvc" / template).resolve() == PAGE.resolve()


# --------------------------------------------------------------------------------------------------
# The plot definitions
# --------------------------------------------------------------------------------------------------


def test_every_plot_reads_stage_outputs_through_a_template_that_exists():
    from dvc.repo import Repo

    with Repo(str(REPO)) as repo:
        outs = [Path(o.fs_path).relative_to(REPO).as_posix() for o in repo.index.outs]
    builtin = {"linear", "simple", "scatter", "scatter_jitter", "smooth", "confusion", "confusion_normalized",
               "bar_horizontal", "bar_horizontal_sorted"}
    for plot_id, props in _definitions().items():
        files = list(_sources(props)) or [plot_id]
        for f in files:
            assert any(f == o or f.startswith(o + "/") for o in outs), f"{plot_id}: {f} is no stage output"
        template = props.get("template")
        assert template is None or template in builtin or (TEMPLATE_DIR / f"{template}.json").is_file(), plot_id
        if props.get("y"):
            assert props.get("title") and props.get("x_label"), f"{plot_id}: untitled"


@cache
def _logged_depth_series() -> frozenset[str]:
    """The dvclive names one training step logs with every optional figure on (learned pose with velocity
    supervision, GCPA diagnostics): the step's logs as the loop names them, and the learning rate."""
    from pipeline.config import LossConfig, ModelConfig, PoseConfig
    from pipeline.models.depth_net import DepthNet
    from pipeline.models.pose import PoseNet
    from pipeline.train.step import DIAGNOSTIC_GROUPS, training_losses

    b, h, w = 2, 64, 96
    gen = torch.Generator().manual_seed(0)
    k = torch.tensor([[0.6 * w, 0, w / 2, 0], [0, 0.6 * w, h / 2, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]).expand(b, 4, 4)
    t_world = torch.eye(4, dtype=torch.float64).repeat(b, 3, 1, 1)
    t_world[:, 1, 2, 3], t_world[:, 2, 2, 3] = -1.0, 1.0  # prev 1 m behind, next 1 m ahead
    batch = {
        "easy": torch.rand(b, 3, 3, h, w, generator=gen), "hard": torch.rand(b, 3, h, w, generator=gen),
        "easy_aug": torch.rand(b, 3, 3, h, w, generator=gen), "translated": torch.ones(b, dtype=torch.bool),
        "T_world_cam": t_world, "K": k.contiguous(), "inv_K": torch.linalg.inv(k), "translation_m": torch.ones(b, 2),
    }
    torch.manual_seed(0)
    logs = training_losses(batch, DepthNet(ModelConfig()), PoseNet(PoseConfig()), ModelConfig(),
                           LossConfig(velocity_weight=0.1), "learned", diagnose=True).logs
    # the loop's naming (pipeline/train/loop.py, _log): diagnostic groups as they are, loss terms under loss/
    return frozenset({key if key.split("/")[0] in DIAGNOSTIC_GROUPS else f"loss/{key}" for key in logs} | {"lr"})


def _logged_gan_series() -> set[str]:
    from pipeline.config import GanProfile
    from pipeline.translation.stats import SetStats, distances
    from pipeline.translation.train import CycleGan

    torch.manual_seed(0)
    gan = CycleGan(GanProfile(ngf=4, n_blocks=1, ndf=4), torch.device("cpu"))
    losses = gan.step(torch.rand(1, 3, 32, 32), torch.rand(1, 3, 32, 32))
    image = (torch.rand(16, 16, 3) * 255).to(torch.uint8).numpy()
    heldout = distances(SetStats.of([image]), SetStats.of([image]))
    return {f"loss/{k}" for k in losses} | {f"heldout/{k}" for k in heldout} | {"lr"}


def _plotted_series(run_dir: str) -> set[str]:
    """dvclive names drawn from ``<run_dir>/dvclive/plots/metrics``; each field must be the column dvclive
    writes (the name's last part)."""
    prefix = f"{run_dir}/dvclive/plots/metrics/"
    out = set()
    for props in _definitions().values():
        for f, fields in _sources(props).items():
            if f.startswith(prefix):
                name = f[len(prefix):].removesuffix(".tsv")
                assert fields == [name.split("/")[-1]], f"{f}: dvclive's column is {name.split('/')[-1]!r}"
                out.add(name)
    return out


@pytest.mark.parametrize("run", DEPTH_RUNS)
def test_the_page_draws_every_series_a_depth_training_logs_under_its_dvclive_name(run):
    assert _plotted_series(f"models/promptmono/{run}") == _logged_depth_series() - NOT_PLOTTED


def test_the_page_draws_every_series_a_cyclegan_logs_under_its_dvclive_name():
    keys = yaml.safe_load((REPO / "params.yaml").read_text(encoding="utf8"))["translation"]["targets"]
    logged = _logged_gan_series()
    for key in keys:
        assert _plotted_series(f"models/cyclegan/{key}") == logged, key


def test_evaluation_plots_read_columns_the_reports_have():
    for props in (_definitions()["eval/by_condition"], _definitions()["eval/by_distance"]):
        for f, fields in _sources(props).items():
            header = (REPO / f).read_text(encoding="utf8").splitlines()[0].split(",")
            assert set(fields) | {props["x"]} <= set(header), f


def test_dvc_plots_show_draws_the_evaluation_charts_from_the_committed_reports():
    dvc = shutil.which("dvc") or str(Path(sys.executable).with_name("dvc"))
    ids = ["eval/by_condition", "eval/by_distance"]
    result = subprocess.run([dvc, "plots", "show", "--json", *ids], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    shown = json.loads(result.stdout)
    assert not shown.get("errors"), shown["errors"]
    for plot_id in ids:
        (chart,) = shown["data"][plot_id]
        props, spec = _definitions()[plot_id], chart["content"]
        rows = sum(len(fields) * (len((REPO / f).read_text().splitlines()) - 1)  # one point per row and field
                   for f, fields in _sources(props).items())
        assert chart["type"] == "vega" and len(spec["data"]["values"]) == rows, plot_id
        assert spec["title"]["text"] == props["title"] and "<DVC_METRIC" not in json.dumps(spec), plot_id


@pytest.mark.parametrize("template", ["runs", "runs_grid"])
def test_the_training_templates_fill_every_anchor(template):
    from dvc_render import VegaRenderer

    points = [{"step": "2", "dvc_inferred_y_value": "0.5", "rev": "workspace", "field": "0",
               "filename": f"{run}/dvclive/plots/metrics/loss/photometric/0.tsv"} for run in DEPTH_RUNS]
    renderer = VegaRenderer(points, "train/photometric", template=template, template_dir=str(TEMPLATE_DIR),
                            x="step", y="dvc_inferred_y_value", title="L_p", x_label="training step", y_label="L_p")
    spec = json.dumps(renderer.get_filled_template())
    assert "<DVC_METRIC" not in spec and '"L_p"' in spec and '"training step"' in spec
