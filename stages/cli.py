"""The ``promptmono`` command: one subcommand per pipeline stage (also ``python -m stages``)."""

from __future__ import annotations

import errno
import sys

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


#: errors of a full disk or an exhausted quota (their message is the same one line whichever stage hit them)
NO_SPACE = (errno.ENOSPC, errno.EDQUOT)
#: options whose values are where a stage writes (named in the no-space message)
OUTPUT_OPTIONS = ("--out", "--checkpoints", "--output", "--metrics", "--report")


def _written_paths(argv: list[str]) -> list[str]:
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in OUTPUT_OPTIONS]


def is_no_space(e: BaseException) -> bool:
    """A full disk / quota, also when it reaches us without an errno (pyarrow, a worker process)."""
    return isinstance(e, OSError) and (e.errno in NO_SPACE or "No space left on device" in str(e)
                                       or "Disk quota exceeded" in str(e))


def main(argv: list[str] | None = None) -> None:
    """``promptmono``: the typer app, with a full disk reported in one line (outputs are written atomically,
    so what was there before is still there, and a training run resumes from its last checkpoint)."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        app(args=argv, prog_name="promptmono")
    except OSError as e:
        if not is_no_space(e):
            raise
        where = e.filename or " / ".join(_written_paths(argv)) or "an output"
        resume = "; training resumes from its last checkpoint" if argv[:1] == ["train"] else ""
        typer.secho(f"error: no space left on the device writing {where} ({e.strerror or e}); nothing half-written "
                    "was left in place and earlier outputs are intact: free space there (or point the output "
                    f"elsewhere) and run the command again{resume}", fg=typer.colors.RED, err=True)
        sys.exit(1)
