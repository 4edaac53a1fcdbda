"""`promptmono evaluate`: depth metrics of a trained model on the extracted test frames (paper Tables 1-2)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from stages.common import AutoDeviceOption, ParamsOption, SetOption, fail, load, stage_defaults_or_fail, write_metrics


def metrics_document(result) -> dict:
    """The metrics JSON: the model's nested metrics (``night.60m.abs_rel``), the baselines and the model."""
    meta = result.model
    return {
        **result.metrics,
        "baselines": result.baselines,
        "model": {k: meta.get(k) for k in ("kind", "steps", "prompt_module", "pose_source", "train_data", "profile",
                                            "backbone", "size")},
        "protocol": result.protocol,
        "scaling": result.scaling,
        "intervals": result.intervals,
        **({"pose": result.pose} if result.pose else {}),
        **({"test_time_translation": result.test_time_translation} if result.test_time_translation else {}),
        **({"translated_day_test": result.translated_day_test} if result.translated_day_test else {}),
        **({"prompt": result.prompt} if result.prompt else {}),
    }


def evaluate(
    dataset: Annotated[str, typer.Option(help="robotcar | nuscenes (selects eval.protocols / eval.caps_m).")],
    frames: Annotated[
        Optional[Path], typer.Option(help="Frame folder of `promptmono extract` (frames.parquet, images/, gt/).")
    ] = None,
    model: Annotated[
        Optional[Path], typer.Option(help="model.pt of `promptmono train` (or its folder), or a Monodepth2 folder "
                                          "(encoder.pth, depth.pth).")
    ] = None,
    metrics_out: Annotated[
        Optional[Path], typer.Option("--metrics", help="Metrics JSON to write (metrics/DATASET.json; DVC metrics).")
    ] = None,
    report: Annotated[
        Optional[Path], typer.Option(help="Markdown report (reports/DATASET.md): paper-style tables.")
    ] = None,
    qualitative: Annotated[
        Optional[Path],
        typer.Option(help="Qualitative PNG: input | prediction | GT rows (reports/DATASET_qualitative.png)."),
    ] = None,
    bins_csv: Annotated[
        Optional[Path],
        typer.Option(help="Per-distance abs_rel CSV for a DVC plot (reports/DATASET_abs_rel_by_distance.csv)."),
    ] = None,
    per_image: Annotated[Optional[Path], typer.Option(help="Also write per-image metrics here (CSV).")] = None,
    test_time_translations: Annotated[
        Optional[Path],
        typer.Option(help="Day translations of the challenging test images (data/translated/test-time/DATASET, "
                          "stage gan_translate_test); read only with eval.test_time_translation=true."),
    ] = None,
    translated_day_test: Annotated[
        Optional[Path],
        typer.Option(help="Day test images translated to night / rain by the GAN's G_A (data/translated/day-test/"
                          "DATASET, stage gan_translate_day_test); read only with eval.translated_day_test=true."),
    ] = None,
    data_label: Annotated[
        Optional[str], typer.Option(help="What the frames are, for the report's 'ours (this run, ...)' rows.")
    ] = None,
    device: AutoDeviceOption = "auto",
    params: ParamsOption = Path("params.yaml"),
    set_: SetOption = None,
) -> None:
    """Evaluate a depth model on the test frames of one dataset under the protocol `eval.protocols.DATASET`
    (robotcar_adds: ADDS order, median ratio over all GT then cap 40 / 60 m; robotcar_rnw: RNW/STEPS order,
    needs Mstar frames; nuscenes_md4all: 0.1 < gt < 80 m). Per-image abs_rel, sq_rel, rmse, rmse_log and
    delta < 1.25^k are averaged per condition (RobotCar day / night; nuScenes day-clear / night / day-rain)
    and cap. `eval.scaling: none` scores metric depth (velocity-supervised models) without the median
    ratio. Two baselines are scored alongside: a flat depth map and the mean GT depth, per 10-px cell
    (`eval.prior_cell_px`), of the test images of the other stretches / scenes (`eval.cluster_stretch_m`).
    Writes the metrics JSON (e.g. `night.60m.abs_rel`, `baselines.flat...`), a markdown report laid out
    like the paper's tables with the published numbers beside ours, a qualitative figure and a
    per-distance abs_rel CSV. With `eval.test_time_translation: true` the night (and rain) test images are
    replaced by their day translations from --test-time-translations first: paper Table 1's
    "Monodepth2 + CycleGAN" row when the model was trained on day images only (`train.data: day`). With
    `eval.translated_day_test: true` the day test images translated to each challenging condition by its GAN
    (--translated-day-test) are scored too, against the day GT, as `night_translated` (`day-rain_translated`):
    beside the rendered conditions, the gap between the two is the translation's.

    In the repository root, the path options left out are those dvc.yaml's stage evaluate@DATASET passes
    (--per-image only when given): `promptmono evaluate --dataset robotcar` runs that stage's command."""
    from pipeline.config import ConfigError
    from pipeline.data.errors import DataError
    from pipeline.data.manifest import ManifestError
    from pipeline.evaluation.evaluate import run_evaluation
    from pipeline.evaluation.protocols import ProtocolError
    from pipeline.evaluation.report import write_per_image, write_report
    from pipeline.models.checkpoint import CheckpointError
    from pipeline.utils.device import DeviceError

    paths = stage_defaults_or_fail(
        "evaluate", dataset,
        {"--frames": frames, "--model": model, "--metrics": metrics_out, "--report": report,
         "--qualitative": qualitative, "--bins-csv": bins_csv, "--test-time-translations": test_time_translations,
         "--translated-day-test": translated_day_test},
        required=("--frames", "--model", "--metrics", "--report", "--qualitative", "--bins-csv"))
    frames, model, metrics_out, report, qualitative, bins_csv, test_time_translations, translated_day_test = \
        paths.values()
    cfg = load(params, set_).eval
    try:
        result = run_evaluation(model, frames, dataset, cfg, device=device, progress=True, log=typer.echo,
                                test_time_dir=test_time_translations, translated_dir=translated_day_test)
    except (ConfigError, DataError, ManifestError, ProtocolError, CheckpointError, DeviceError) as e:
        fail(str(e))
    label = data_label or str(frames)  # the report gives each condition's own test-frame count
    write_report(result, dataset, result.model, report, qualitative, bins_csv, data_label=label)
    if per_image is not None:
        write_per_image(result, per_image)
    document = metrics_document(result)
    write_metrics(metrics_out, document)
    largest = f"{int(result.caps[-1])}m"
    typer.echo(json.dumps({c: {k: document[c][largest][k] for k in ("abs_rel", "rmse", "a1")}
                           for c in result.conditions}, sort_keys=True))
