"""The ``promptmono`` command: one subcommand per pipeline stage (also ``python -m stages``)."""

from __future__ import annotations

import typer

from stages import (
    evaluate,
    export,
    extract,
    gan_train,
    gan_translate,
    gan_translate_test,
    pairs,
    predict,
    report,
    show,
    summary,
    synth,
    train,
)

app = typer.Typer(
    name="promptmono",
    help="PromptMono pipeline stages (each is also a DVC stage in dvc.yaml). "
    "Every command reads params.yaml (--params) and accepts --set key=value overrides.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
    rich_markup_mode="markdown",
)
app.command("synth")(synth.synth)
app.command("synth-check")(synth.synth_check)
app.command("show-metrics")(show.show_metrics)
app.add_typer(extract.app, name="extract")
gan = typer.Typer(
    help="CycleGAN translation of day-clear training images into night / rain (paper Eq. 3), and of test images "
    "back to day (Table 1, Monodepth2 + CycleGAN).", no_args_is_help=True
)
gan.command("train")(gan_train.train)
gan.command("translate")(gan_translate.translate)
gan.command("translate-test")(gan_translate_test.translate_test)
app.add_typer(gan, name="gan")
app.command("pairs")(pairs.pairs)
app.command("summary")(summary.summary)
app.command("train")(train.train)
app.command("evaluate")(evaluate.evaluate)
app.command("report")(report.report)
app.command("predict")(predict.predict)
app.command("export")(export.export)
