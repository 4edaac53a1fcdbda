"""The ``promptmono`` command: one subcommand per pipeline stage (also ``python -m stages``)."""

from __future__ import annotations

import errno
import shutil
import sys
from pathlib import Path

import typer

from stages import (
    evaluate,
    export,
    extract,
    gan_score,
    gan_train,
    gan_translate,
    gan_translate_day_test,
    gan_translate_test,
    pairs,
    predict,
    pretrain,
    preview,
    readme,
    report,
    show,
    summary,
    synth,
    train,
)
from stages.help_markup import PlaceholderSafeGroup

app = typer.Typer(
    name="promptmono",
    help="PromptMono pipeline stages (each is also a DVC stage in dvc.yaml) and the tools around them. "
    "The commands that read params.yaml take --params and --set key=value overrides (dvc exp run -S syntax).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
    rich_markup_mode="markdown",
    cls=PlaceholderSafeGroup,
)
app.command("synth")(synth.synth)
app.command("synth-check")(synth.synth_check)
app.command("synth-paired")(synth.synth_paired)
app.command("show-metrics")(show.show_metrics)
app.add_typer(extract.app, name="extract")
gan = typer.Typer(
    help="CycleGAN translation of day-clear training images into night / rain (paper Eq. 4), of test images "
    "back to day (Table 1, Monodepth2 + CycleGAN), and of day test images into night / rain (the transfer gap).",
    no_args_is_help=True
)
gan.command("train")(gan_train.train)
gan.command("translate")(gan_translate.translate)
gan.command("translate-test")(gan_translate_test.translate_test)
gan.command("translate-day-test")(gan_translate_day_test.translate_day_test)
gan.command("score")(gan_score.score)
app.add_typer(gan, name="gan")
app.command("pairs")(pairs.pairs)
app.command("summary")(summary.summary)
app.command("pretrain")(pretrain.pretrain)
app.command("train")(train.train)
app.command("evaluate")(evaluate.evaluate)
app.command("report")(report.report)
app.command("predict")(predict.predict)
app.command("export")(export.export)
app.command("readme")(readme.readme)
app.command("preview")(preview.preview)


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


#: below this many free bytes where a stage writes, a dead worker is reported as a full disk
LOW_SPACE_BYTES = 1 << 20


def _free_bytes(path: str) -> int | None:
    """Free bytes on the file system holding ``path`` (or its nearest existing parent); None if unknown."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return None


def _no_space_message(where: str, why: str, argv: list[str]) -> str:
    resume = "; training resumes from its last checkpoint" if argv[:1] == ["train"] else ""
    return (f"error: no space left on the device writing {where} ({why}); nothing half-written was left in place "
            "and earlier outputs are intact: free space there (or point the output elsewhere) and run the command "
            f"again{resume}")


def main(argv: list[str] | None = None) -> None:
    """``promptmono``: the typer app, with a full disk reported in one line (outputs are written atomically,
    so what was there before is still there, and a training run resumes from its last checkpoint)."""
    argv = sys.argv[1:] if argv is None else argv
    from pipeline.utils.workers import WorkerDied

    try:
        app(args=argv, prog_name="promptmono")
    except OSError as e:
        if not is_no_space(e):
            raise
        where = e.filename or " / ".join(_written_paths(argv)) or "an output"
        typer.secho(_no_space_message(where, e.strerror or str(e), argv), fg=typer.colors.RED, err=True)
        sys.exit(1)
    except WorkerDied as e:
        # a worker that dies on a full disk (seen in extraction) reports nothing: say what the disk says
        free = {p: _free_bytes(p) for p in _written_paths(argv)}
        full = [p for p, n in free.items() if n is not None and n < LOW_SPACE_BYTES]
        message = (_no_space_message(" / ".join(full), "a worker process died with the disk full", argv) if full
                   else f"error: {e}")
        typer.secho(message, fg=typer.colors.RED, err=True)
        sys.exit(1)
