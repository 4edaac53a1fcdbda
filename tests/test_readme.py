"""README.md: its measured figures are the committed metrics' (`promptmono readme --check`), it carries no
hand-copied metric, its quick start fits a screen, and every link resolves inside the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from pipeline.evaluation.paper import TABLE1, TABLE2, TABLE3, TABLE4
from stages.cli import app
from stages.readme import ReadmeError, blocks, fill
from stages.readme_figures import FigureError, Sources, make_figure, pipeline_stages

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
#: the user documents whose links must resolve (the README and the developer documents beside it)
DOCUMENTS = (README, REPO / "docs" / "development.md", REPO / "CHANGELOG.md")
QUICK_START_LINES = 25
#: a figure with three or more decimals: a metric, the kind of figure that goes stale when copied by hand
THREE_DECIMALS = re.compile(r"(?<![\w.])\d+\.\d{3,}(?![\d])")


@pytest.fixture(scope="module")
def sources() -> Sources:
    return Sources(REPO)  # one per module: the parameter counts build the networks once


@pytest.fixture(scope="module")
def readme_text() -> str:
    return README.read_text(encoding="utf-8")


def _figures(sources: Sources):
    return lambda name: make_figure(name, sources)


def test_every_generated_figure_matches_the_committed_metrics(readme_text, sources):
    _, stale = fill(readme_text, _figures(sources))
    assert stale == [], f"stale README blocks {stale}: run `promptmono readme --write`"


def test_a_planted_stale_figure_is_named_by_the_check(readme_text, sources):
    depth = next(b for b in blocks(readme_text) if b.name == "demo-depth")
    planted = depth.body
    first = re.search(r"\d\.\d{3}", planted)
    wrong = f"{(float(first.group()) + 0.001) % 10:.3f}"
    stale_text = readme_text[:depth.start] + planted[:first.start()] + wrong + planted[first.end():] \
        + readme_text[depth.end:]
    fixed, stale = fill(stale_text, _figures(sources))
    assert stale == ["demo-depth"]
    assert fixed == fill(readme_text, _figures(sources))[0]


def test_the_cli_check_fails_on_a_stale_inline_figure_and_write_repairs_it(tmp_path, sources):
    size = make_figure("synth-size", sources)
    page = tmp_path / "page.md"
    page.write_text("The tree is <!-- generated:synth-size -->1 MB in 2 files<!-- /generated --> in all.\n")
    runner = CliRunner()
    check = runner.invoke(app, ["readme", "--check", "--readme", str(page), "--root", str(REPO)])
    assert check.exit_code == 1 and "synth-size" in check.output
    write = runner.invoke(app, ["readme", "--write", "--readme", str(page), "--root", str(REPO)])
    assert write.exit_code == 0, write.output
    assert page.read_text() == f"The tree is <!-- generated:synth-size -->{size}<!-- /generated --> in all.\n"
    assert runner.invoke(app, ["readme", "--check", "--readme", str(page), "--root", str(REPO)]).exit_code == 0


def test_blocks_fill_on_their_own_lines_or_inline():
    text = "a <!-- generated:x -->old<!-- /generated --> b\n<!-- generated:y -->\nold\nlines\n<!-- /generated -->\n"
    filled, stale = fill(text, {"x": " 1 s ", "y": "\n| t |\n"}.__getitem__)
    assert filled == ("a <!-- generated:x -->1 s<!-- /generated --> b\n"
                      "<!-- generated:y -->\n| t |\n<!-- /generated -->\n")
    assert stale == ["x", "y"]
    assert fill(filled, {"x": "1 s", "y": "| t |"}.__getitem__) == (filled, [])


@pytest.mark.parametrize("text", [
    "<!-- generated:x -->never closed",
    "<!-- generated:x --> a <!-- generated:y -->b<!-- /generated --> <!-- /generated -->",
    "stray <!-- /generated -->",
])
def test_markers_that_do_not_pair_up_are_an_error(text):
    with pytest.raises(ReadmeError):
        blocks(text)


def _resnet_generator_parameters(ngf: int, blocks: int) -> int:
    """Weights + biases of CycleGAN's ResNet generator: 7x7 in, two stride-2 3x3 down, ``blocks`` x two 3x3 at
    4 ngf, two 3x3 transposed up, 7x7 out (InstanceNorm without affine parameters)."""
    g = ngf
    return ((49 * 3 * g + g) + (9 * g * 2 * g + 2 * g) + (9 * 2 * g * 4 * g + 4 * g)
            + blocks * 2 * (9 * 4 * g * 4 * g + 4 * g) + (9 * 4 * g * 2 * g + 2 * g) + (9 * 2 * g * g + g)
            + (49 * g * 3 + 3))


def _patchgan_parameters(ndf: int) -> int:
    """The 70x70 PatchGAN (3 layers): 4x4 convs 3 -> d -> 2d -> 4d -> 8d -> 1, all with biases."""
    d = ndf
    return (16 * 3 * d + d) + (16 * d * 2 * d + 2 * d) + (16 * 2 * d * 4 * d + 4 * d) + (16 * 4 * d * 8 * d + 8 * d) \
        + (16 * 8 * d + 1)


def test_the_gan_parameter_blocks_count_the_networks_of_each_profile(sources):
    """The faithful profile is the published CycleGAN (11,378,179 + 2,764,737, as tests/test_cyclegan.py checks the
    official layout); the demo profile is what params.yaml gives it, counted in closed form."""
    assert (_resnet_generator_parameters(64, 9), _patchgan_parameters(64)) == (11_378_179, 2_764_737)
    assert make_figure("gan-parameters-faithful", sources) == "11,378,179 + 2,764,737"
    demo = {"ngf": 64, "n_blocks": 9, "ndf": 64, "n_layers_d": 3} | sources.params["translation"]["profiles"]["demo"]
    assert demo["n_layers_d"] == 3  # the closed form above
    generator, discriminator = _resnet_generator_parameters(demo["ngf"], demo["n_blocks"]), _patchgan_parameters(
        demo["ndf"])
    assert make_figure("gan-parameters-demo", sources) == f"{generator:,} + {discriminator:,}"


def test_an_unknown_block_name_is_an_error(sources):
    with pytest.raises(FigureError, match="no generator for block 'demo-nothing'"):
        make_figure("demo-nothing", sources)


def test_the_timings_block_lists_every_stage_of_dvc_yaml(readme_text, sources):
    stages = pipeline_stages(yaml.safe_load((REPO / "dvc.yaml").read_text()), sources.params)
    assert {"synth", "gan_translate_test@nuscenes-rain", "raw_index_robotcar", "synth_paired",
            "gan_score@robotcar-night", "train@nuscenes"} <= set(stages)
    timings = next(b for b in blocks(readme_text) if b.name == "demo-timings").body
    listed = {line.split()[0] for line in timings.splitlines() if line and line[0].isalpha()}
    assert set(stages) <= listed, sorted(set(stages) - listed)


def _leaves(tree):
    if isinstance(tree, dict):
        for v in tree.values():
            yield from _leaves(v)
    elif isinstance(tree, list):
        for v in tree:
            yield from _leaves(v)
    else:
        yield tree


def _allowed_figures() -> set[str]:
    """The paper's published numbers and params.yaml's values (settings, not measurements)."""
    values = [v for table in (TABLE1, TABLE2, TABLE3, TABLE4) for row in table for v in row.values.values()]
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    settings = {str(v) for v in _leaves(params) if isinstance(v, float)}
    return {f"{v:.3f}" for v in values} | settings


def _outside_blocks(text: str) -> str:
    parts, last = [], 0
    for b in blocks(text):
        parts.append(text[last:b.start])
        last = b.end
    return "".join(parts + [text[last:]])


def test_no_metric_is_copied_by_hand_outside_the_generated_blocks(readme_text):
    """A three-decimal figure outside a generated block must be a published number of the paper or a setting."""
    loose = set(THREE_DECIMALS.findall(_outside_blocks(readme_text))) - _allowed_figures()
    assert not loose, f"figures outside generated blocks (generate them from metrics/): {sorted(loose)}"
    planted = readme_text.replace("## 2. Pipeline overview", "abs_rel 0.248 by day\n\n## 2. Pipeline overview")
    assert set(THREE_DECIMALS.findall(_outside_blocks(planted))) - _allowed_figures() == {"0.248"}


def test_the_quick_start_fits_a_screen(readme_text):
    section = readme_text.split("## Quick start\n", 1)[1].split("\nContents:", 1)[0]
    assert len(section.strip("\n").splitlines()) <= QUICK_START_LINES
    for needed in ("make demo", "promptmono predict", "dvc exp run", "--baseline", "docs/real_data.md", "GPU"):
        assert needed in section


def test_the_documents_name_no_issue(readme_text):
    for path in DOCUMENTS:
        assert not re.search(r"\bissues? \d+|(?:^|\s)#\d+\b", path.read_text(encoding="utf-8"), re.I), path


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S)
    return {_slug(m) for m in re.findall(r"^#+ (.+)$", text, re.M)}


def test_every_link_resolves_inside_the_repository():
    for path in DOCUMENTS:
        for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+://", target):
                continue
            file, _, anchor = target.partition("#")
            resolved = (path.parent / file).resolve() if file else path
            assert resolved.exists() and (resolved == REPO or REPO in resolved.parents), f"{path.name}: {target}"
            if anchor:
                assert anchor in _anchors(resolved), f"{path.name}: {target}: no such heading"
