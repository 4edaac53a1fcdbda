"""The README's generated figures (`promptmono readme`): one generator per block name, each reading only
committed files of the repository.

==========================  =====================================================================================
block                       made from
==========================  =====================================================================================
demo-depth                  metrics/{robotcar,nuscenes}.json: the tables `show-metrics --depth` prints
demo-test-sets              the same files' ``counts.frames`` per condition (and clusters of the mean-depth baseline)
demo-training-samples       metrics/pairs/<dataset>.json ``samples``
demo-versus-baselines       metrics/<dataset>.json: in how many condition x cap rows the model's abs_rel is
                            below each trivial baseline's (point values)
demo-timings                dvc.lock + every stage's metrics ``stage_seconds`` (`show-metrics --timings`), and
                            the dvc.yaml stages the lock lacks
demo-stage-total            the sum of those ``stage_seconds``
synth-seconds, synth-size   metrics/synth_timing.json; dvc.lock's size and file count of data/raw/synthetic
train-seconds               metrics/train/<dataset>.json ``steps`` and ``train_seconds``
gan-heldout                 metrics/gan/<key>.json ``heldout`` per entry of params.yaml translation.targets
gan-score                   metrics/gan_score/<key>.json (the translation score on paired renders)
cpu-step-time, bench-*      bench/results/train_step_time.json, extract_throughput.json; reports/faults.json
gpu-figures                 bench/results/gpu_check.json, or "unmeasured" while it does not exist
synthetic-realism           metrics/synthetic.json (default profile) and reports/bench_synthetic_realism.json (the
                            bench profile's synth-check output) ``realism``, beside the goals of REALISM_GOALS
model-parameters, gcpa-*    the networks params.yaml's ``model`` describes, built with random weights
gan-parameters-*            the CycleGAN generator and discriminator of params.yaml's ``translation.profiles``
                            entry (faithful, demo), built with random weights
==========================  =====================================================================================
"""

from __future__ import annotations

import dataclasses
import json
from functools import cached_property
from pathlib import Path
from typing import Callable

import yaml

from pipeline.evaluation.clusters import cluster_plural
from pipeline.evaluation.tables import (
    NOT_CAPS,
    NOT_CONDITIONS,
    depth_table,
    gan_table,
    gpu_table,
    markdown_table,
    stage_timings,
    step_time_table,
    timings_table,
    translation_score_table,
)

DATASETS = ("robotcar", "nuscenes")
DATASET_TITLE = {"robotcar": "RobotCar", "nuscenes": "nuScenes"}
SYNTHETIC_TREE = "data/raw/synthetic"
BASELINES = (("flat", "flat"), ("mean_depth", "mean-depth"))
MEGABYTE = 10**6
UNMEASURED = ("**unmeasured**: `bench/gpu_check.py` has not been run on a GPU yet (it writes "
              "bench/results/gpu_check.json)")


class FigureError(ValueError):
    """A block name no generator knows, or a committed file a figure needs that is missing."""


class Sources:
    """The committed files under ``root`` that the figures read (each parsed once)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self._json: dict[str, dict | None] = {}
        self._made: dict[str, object] = {}

    def once(self, key: str, make: Callable[[], object]):
        """``make()``, computed once per Sources (the parameter counts build networks)."""
        if key not in self._made:
            self._made[key] = make()
        return self._made[key]

    def json(self, rel: str, required: bool = True) -> dict | None:
        if rel not in self._json:
            path = self.root / rel
            self._json[rel] = json.loads(path.read_text()) if path.is_file() else None
        if self._json[rel] is None and required:
            raise FigureError(f"{rel}: missing (run `dvc repro` or the benchmark that writes it)")
        return self._json[rel]

    def yaml(self, rel: str) -> dict:
        path = self.root / rel
        if not path.is_file():
            raise FigureError(f"{rel}: missing")
        return yaml.safe_load(path.read_text()) or {}

    @cached_property
    def lock(self) -> dict:
        return self.yaml("dvc.lock")

    @cached_property
    def params(self) -> dict:
        return self.yaml("params.yaml")

    def depth(self) -> dict[str, dict]:
        """dataset -> metrics/<dataset>.json, for the datasets whose file exists."""
        found = {d: self.json(f"metrics/{d}.json", required=False) for d in DATASETS}
        found = {d: m for d, m in found.items() if m is not None}
        if not found:
            raise FigureError("metrics/robotcar.json, metrics/nuscenes.json: missing (run `dvc repro`)")
        return found

    def translation_keys(self) -> list[str]:
        return list((self.params.get("translation") or {}).get("targets") or {})


# --------------------------------------------------------------------------------------------------
# dvc.yaml
# --------------------------------------------------------------------------------------------------


def _lookup(params: dict, reference: str):
    """The value of a ``${a.b}`` reference of dvc.yaml in params.yaml."""
    value = params
    for part in reference.strip("${} ").split("."):
        value = value[part]
    return value


def pipeline_stages(dvc_yaml: dict, params: dict) -> list[str]:
    """Every stage name of dvc.yaml with its ``foreach`` expanded as DVC names it (``train@robotcar``)."""
    names = []
    for name, stage in (dvc_yaml.get("stages") or {}).items():
        items = stage.get("foreach")
        if items is None:
            names.append(name)
            continue
        items = _lookup(params, items) if isinstance(items, str) else items
        names += [f"{name}@{key}" for key in (items if isinstance(items, dict) else items)]
    return names


# --------------------------------------------------------------------------------------------------
# The demo's depth figures
# --------------------------------------------------------------------------------------------------


def demo_depth(s: Sources) -> str:
    tables = "\n\n".join(depth_table(d, m) for d, m in s.depth().items())
    return f"```\n{tables}\n```"


def _conditions(metrics: dict) -> list[str]:
    return [c for c, v in metrics.items() if c not in NOT_CONDITIONS and isinstance(v, dict) and "counts" in v]


def _rows(metrics: dict):
    """``(condition, cap)`` of every scored row of a metrics file."""
    return [(c, cap) for c in _conditions(metrics) for cap in metrics[c] if cap not in NOT_CAPS]


def demo_test_sets(s: Sources) -> str:
    parts = []
    for dataset, m in s.depth().items():
        clusters = (((m.get("baselines") or {}).get("mean_depth") or {}).get("estimate") or {}).get("clusters") or {}
        conditions = ", ".join(
            f"{c} {m[c]['counts']['frames']}" + (f" ({clusters[c]} {cluster_plural(dataset)})" if c in clusters else "")
            for c in _conditions(m))
        parts.append(f"{DATASET_TITLE[dataset]} {conditions}")
    return "; ".join(parts)


def demo_training_samples(s: Sources) -> str:
    return ", ".join(f"{DATASET_TITLE[d]} {s.json(f'metrics/pairs/{d}.json')['samples']}" for d in s.depth())


def demo_versus_baselines(s: Sources) -> str:
    rows = [(d, m, c, cap) for d, m in s.depth().items() for c, cap in _rows(m)]
    parts = []
    for key, title in BASELINES:
        scored = [(d, c, cap, m[c][cap]["abs_rel"], (((m.get("baselines") or {}).get(key) or {}).get(c) or {})
                   .get(cap, {}).get("abs_rel")) for d, m, c, cap in rows]
        scored = [r for r in scored if r[4] is not None]
        above = [f"{DATASET_TITLE[d]} {c} {cap}" for d, c, cap, model, base in scored if model >= base]
        parts.append(f"below the {title} baseline's in {len(scored) - len(above)} of {len(scored)} rows"
                     + (f" (not below it: {', '.join(above)})" if above else ""))
    return "; ".join(parts)


# --------------------------------------------------------------------------------------------------
# Timings and sizes
# --------------------------------------------------------------------------------------------------


def _timing_rows(s: Sources) -> tuple[list[tuple[str, float | None]], list[str]]:
    """``(rows of the stages in dvc.lock, dvc.yaml stages the lock lacks)``."""
    rows = stage_timings(s.lock, lambda rel: s.json(rel, required=False))
    locked = {name for name, _ in rows}
    missing = [n for n in pipeline_stages(s.yaml("dvc.yaml"), s.params) if n not in locked]
    return rows, missing


def demo_timings(s: Sources) -> str:
    rows, missing = _timing_rows(s)
    silent = [name for name, seconds in rows if seconds is None]
    note = (f"\n\n`-`: the stage writes no metrics file, so no `stage_seconds` ({', '.join(silent)})." if silent
            else "")
    return f"```\n{timings_table(rows, not_run=missing)}\n```{note}"


def demo_stage_total(s: Sources) -> str:
    rows, _ = _timing_rows(s)
    return f"{sum(sec for _, sec in rows if sec is not None):.0f} s"


def _synth_out(s: Sources) -> dict:
    outs = ((s.lock.get("stages") or {}).get("synth") or {}).get("outs") or []
    found = [o for o in outs if o.get("path") == SYNTHETIC_TREE]
    if not found:
        raise FigureError(f"dvc.lock: stage synth has no output {SYNTHETIC_TREE}")
    return found[0]


def synth_seconds(s: Sources) -> str:
    t = s.json("metrics/synth_timing.json")
    return f"{t['stage_seconds']:.0f} s with {t['workers']} workers ({t['profile']} profile)"


def synth_size(s: Sources) -> str:
    out = _synth_out(s)
    return f"{out['size'] / MEGABYTE:,.0f} MB in {out['nfiles']:,} files"


def train_seconds(s: Sources) -> str:
    parts = []
    for d in s.depth():
        t = s.json(f"metrics/train/{d}.json")
        parts.append(f"{DATASET_TITLE[d]} {t['steps']} steps in {t['train_seconds']:.0f} s "
                     f"({t['train_seconds'] / t['steps']:.2f} s per step)")
    return ", ".join(parts)


#: (realism key per dataset or None, what it is, goal in words, test of the goal): the figures
#: ``synth-check`` writes (defined in pipeline/synthetic/realism.py) and the hardness asked of the bench world
REALISM_GOALS = (
    ({"robotcar": "prior_abs_rel_60m_dense_gt", "nuscenes": "prior_abs_rel_80m_dense_gt"},
     "leave-one-stretch/scene-out mean-depth prior, abs_rel (dense GT, 10-px cells; 60 m / 80 m)", ">= 0.30",
     lambda v: v >= 0.30),
    ({"robotcar": "p90_depth_cv_test_dense_gt", "nuscenes": "p90_depth_cv_test_dense_gt"},
     "coefficient of variation of per-image 90th-percentile depth (test frames)", ">= 0.25", lambda v: v >= 0.25),
    ({"robotcar": "night_from_day_lookup_r2", "nuscenes": "night_from_day_lookup_r2"},
     "night-from-day lookup (day RGB + 6x6 cell), held-out R^2, paired frames", "<= 0.40", lambda v: v <= 0.40),
    ({"robotcar": None, "nuscenes": "rain_from_day_lookup_r2"},
     "rain-from-day lookup, held-out R^2", "<= 0.60", lambda v: v <= 0.60),
    ({"robotcar": "night_low_snr_fraction", "nuscenes": "night_low_snr_fraction"},
     "night GT pixels with local SNR < 1 (written images)", ">= 0.30", lambda v: v >= 0.30),
    ({"robotcar": "night_low_snr_fraction_renderer_linear", "nuscenes": "night_low_snr_fraction_renderer_linear"},
     "the same, renderer's expected SNR of linear luminance", "(diagnostic)", None),
    ({"robotcar": "night_glare_frame_fraction", "nuscenes": "night_glare_frame_fraction"},
     "night frames with saturated glare", ">= 0.20", lambda v: v >= 0.20),
    ({"robotcar": None, "nuscenes": "rain_reflection_dominated_fraction"},
     "rain road pixels where the reflection gives > 30 % of the brightness", "0.30-0.50",
     lambda v: 0.30 <= v <= 0.50),
    ({"robotcar": "day_cast_shadow_fraction", "nuscenes": "day_cast_shadow_fraction"},
     "day GT pixels in a cast sun shadow", ">= 0.20", lambda v: v >= 0.20),
    ({"robotcar": "day_no_direct_sun_fraction", "nuscenes": "day_no_direct_sun_fraction"},
     "day GT pixels with no direct sun (cast shadows + surfaces facing away)", "(diagnostic)", None),
)
BENCH_REALISM = "reports/bench_synthetic_realism.json"


def _realism_cell(realism: dict | None, dataset: str, key: str | None, met) -> str:
    if key is None or realism is None or realism.get(dataset, {}).get(key) is None:
        return "–"
    value = realism[dataset][key]
    return f"{value:.3f}" if met is None else f"{value:.3f} ({'met' if met(value) else '**missed**'})"


def synthetic_realism(s: Sources) -> str:
    default = s.json("metrics/synthetic.json").get("realism")
    bench = (s.json(BENCH_REALISM, required=False) or {}).get("realism")
    rows = [[what, _realism_cell(bench, "robotcar", keys["robotcar"], met),
             _realism_cell(bench, "nuscenes", keys["nuscenes"], met),
             _realism_cell(default, "robotcar", keys["robotcar"], None),
             _realism_cell(default, "nuscenes", keys["nuscenes"], None), goal]
            for keys, what, goal, met in REALISM_GOALS]
    return markdown_table(["figure", "bench RobotCar", "bench nuScenes", "default RobotCar", "default nuScenes",
                           "goal (bench)"], rows)


# --------------------------------------------------------------------------------------------------
# GANs
# --------------------------------------------------------------------------------------------------


def gan_heldout(s: Sources) -> str:
    return gan_table([(k, s.json(f"metrics/gan/{k}.json", required=False)) for k in s.translation_keys()])


def gan_score(s: Sources) -> str:
    return translation_score_table([(k, s.json(f"metrics/gan_score/{k}.json", required=False))
                                    for k in s.translation_keys()])


# --------------------------------------------------------------------------------------------------
# Benchmarks
# --------------------------------------------------------------------------------------------------


def cpu_step_time(s: Sources) -> str:
    record = s.json("bench/results/train_step_time.json")
    return (f"{step_time_table(record)}\n\n`bench/train_step_time.py` ({record['threads']} threads, torch "
            f"{record['torch']}, pose {record['pose']}, median of {record['repeats']}).")


def bench_step_ratio(s: Sources) -> str:
    results = s.json("bench/results/train_step_time.json")["results"]
    return ", ".join(f"{r['ratio_to_baseline']:.3f}× at {r['size'][0]}×{r['size'][1]}" for r in results
                     if r["variant"] == "gcpa")


def bench_extract(s: Sources) -> str:
    r = s.json("bench/results/extract_throughput.json")
    ms, ratios, e2e = r["ms_per_frame_single_process"], r["ratios"], r["end_to_end"]
    sdk_met = ratios["sdk_style_over_ours"] >= ratios["goal_sdk_style_over_ours_at_least"]
    bare_met = ratios["ours_over_bare"] <= ratios["goal_ours_over_bare_at_most"]
    return (f"{ms['sdk_style']:.1f} vs {ms['ours']:.1f} vs {ms['bare']:.1f} ms per frame (SDK / ours "
            f"{ratios['sdk_style_over_ours']:.1f}×, goal ≥ {ratios['goal_sdk_style_over_ours_at_least']:.0f}× "
            f"{'met' if sdk_met else '**not met**'}; ours / bare {ratios['ours_over_bare']:.2f}, goal ≤ "
            f"{ratios['goal_ours_over_bare_at_most']:.1f} {'met' if bare_met else '**not met**'}); end to end "
            f"{e2e['frames_per_s']:.1f} frames/s ({e2e['frames']} frames + {e2e['test_gt_maps']} GT maps in "
            f"{e2e['seconds']:.1f} s, {e2e['workers']} workers)")


def bench_faults(s: Sources) -> str:
    record = s.json("reports/faults.json")
    tried = [c for c in record["cases"] if c.get("tried")]
    survived = sum(bool(c.get("survived")) for c in tried)
    meta = record["meta"]
    return f"{survived} of {len(tried)} cases survived ({meta['cpus']} CPUs, {meta['seconds']:.0f} s in all)"


def gpu_figures(s: Sources) -> str:
    record = s.json("bench/results/gpu_check.json", required=False)
    return UNMEASURED if record is None else gpu_table(record)


# --------------------------------------------------------------------------------------------------
# Parameter counts (built from params.yaml's model section, random weights)
# --------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ParameterCounts:
    encoders: dict[int, tuple[int, int]]  # layers -> (with the unused ImageNet fc, without)
    decoders: dict[int, int]  # layers -> baseline decoder
    prompt: dict[str, int]  # gcpa / gcpa_3 / gcpa_no_cgpb / pgm_pim
    breakdown: dict[str, int]  # GCPA's parts
    cfg: object


def parameter_counts(s: Sources) -> ParameterCounts:
    return s.once("parameter_counts", lambda: _count_parameters(s))


def _count_parameters(s: Sources) -> ParameterCounts:
    from pipeline.config import load_params
    from pipeline.models.depth_decoder import NUM_CH_DEC, PROMPT_LEVEL, DepthDecoder, build_prompt_module
    from pipeline.models.encoder import ResnetEncoder, encoder_channels
    from pipeline.models.gcpa import count

    cfg = dataclasses.replace(load_params(s.root / "params.yaml").model, pretrained=None)
    channels = NUM_CH_DEC[PROMPT_LEVEL]
    encoders = {}
    for layers in (18, 50):
        enc = ResnetEncoder(layers)
        encoders[layers] = (count(enc), count(enc) - count(enc.encoder.fc))
    plain = dataclasses.replace(cfg, gcpa=False)
    decoders = {layers: count(DepthDecoder(encoder_channels(layers), plain)) for layers in (18, 50)}
    gcpa = build_prompt_module("gcpa", channels, cfg)
    prompt = {"gcpa": count(gcpa),
              "gcpa_3": count(build_prompt_module("gcpa", channels, dataclasses.replace(cfg, num_prompts=3))),
              "gcpa_no_cgpb": count(build_prompt_module("gcpa", channels, dataclasses.replace(cfg, cgpb=False))),
              "pgm_pim": count(build_prompt_module("pgm_pim", channels, cfg))}
    return ParameterCounts(encoders, decoders, prompt, gcpa.parameter_breakdown(), cfg)


def _n(value: int) -> str:
    return f"{value:,}"


def model_parameters(s: Sources) -> str:
    p = parameter_counts(s)
    cfg, b, e18, e50 = p.cfg, p.breakdown, p.encoders[18], p.encoders[50]
    parts = " / ".join(_n(b[k]) for k in ("prompts", "cgpb", "q", "kv", "out_proj"))
    base = e18[0] + p.decoders[18]
    h, w = cfg.prompt_size
    rows = [
        [f"ResNet-18 encoder (incl. the unused ImageNet fc; without it {_n(e18[1])})", _n(e18[0])],
        [f"ResNet-50 encoder (incl. fc; without it {_n(e50[1])})", _n(e50[0])],
        ["baseline (Monodepth2) decoder, R18 / R50", f"{_n(p.decoders[18])} / {_n(p.decoders[50])}"],
        [f"**GCPA** (N = {cfg.num_prompts} prompts of {h}×{w}, k = {cfg.heads} heads, GDFN ×{cfg.ffn_expansion})",
         f"**+{_n(p.prompt['gcpa'])}**"],
        ["… of which prompts / CGPB / Q / K,V / out proj / LNs + τ / GDFN",
         f"{parts} / {_n(b['norms'] + b['temperature'])} / {_n(b['gdfn'])}"],
        ["GCPA with N = 3 prompts", f"+{_n(p.prompt['gcpa_3'])}"],
        ["GCPA w/o CGPB", f"+{_n(p.prompt['gcpa_no_cgpb'])}"],
        ["PGM+PIM (PromptIR)", f"+{_n(p.prompt['pgm_pim'])}"],
        ["R18 depth net: baseline / GCPA / PGM+PIM",
         f"{_n(base)} / **{_n(base + p.prompt['gcpa'])}** / {_n(base + p.prompt['pgm_pim'])}"],
    ]
    return markdown_table(["part", "parameters"], rows)


def gcpa_attention_part(s: Sources) -> str:
    """GCPA without its CGPB convolutions and without the prompt tensor: attention + norms + GDFN."""
    b = parameter_counts(s).breakdown
    return _n(sum(v for k, v in b.items() if k not in ("prompts", "cgpb")))


def gan_parameter_counts(s: Sources, profile: str) -> tuple[int, int]:
    """(generator, discriminator) parameters of the CycleGAN that ``translation.profiles.<profile>`` describes."""
    from pipeline.config import load_params
    from pipeline.models.cyclegan import NLayerDiscriminator, ResnetGenerator, count_parameters

    def build() -> tuple[int, int]:
        gan = load_params(s.root / "params.yaml").translation.selected(profile)
        return (count_parameters(ResnetGenerator(gan.ngf, gan.n_blocks)),
                count_parameters(NLayerDiscriminator(gan.ndf, gan.n_layers_d)))

    return s.once(f"gan_parameters:{profile}", build)


def gan_parameters(profile: str) -> Callable[[Sources], str]:
    """The generator of block ``gan-parameters-<profile>``: ``G + D`` parameter counts."""
    def figure(s: Sources) -> str:
        return " + ".join(_n(n) for n in gan_parameter_counts(s, profile))

    return figure


GENERATORS: dict[str, Callable[[Sources], str]] = {
    "demo-depth": demo_depth,
    "demo-test-sets": demo_test_sets,
    "demo-training-samples": demo_training_samples,
    "demo-versus-baselines": demo_versus_baselines,
    "demo-timings": demo_timings,
    "demo-stage-total": demo_stage_total,
    "synth-seconds": synth_seconds,
    "synth-size": synth_size,
    "train-seconds": train_seconds,
    "gan-heldout": gan_heldout,
    "gan-score": gan_score,
    "cpu-step-time": cpu_step_time,
    "bench-step-ratio": bench_step_ratio,
    "bench-extract": bench_extract,
    "bench-faults": bench_faults,
    "gpu-figures": gpu_figures,
    "synthetic-realism": synthetic_realism,
    "model-parameters": model_parameters,
    "gcpa-attention-part": gcpa_attention_part,
    "gan-parameters-faithful": gan_parameters("faithful"),
    "gan-parameters-demo": gan_parameters("demo"),
}


def make_figure(name: str, sources: Sources) -> str:
    """The content of the block ``name``; FigureError for a name no generator knows."""
    if name not in GENERATORS:
        raise FigureError(f"no generator for block {name!r} (known: {', '.join(GENERATORS)})")
    return GENERATORS[name](sources)
