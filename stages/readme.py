"""`promptmono readme`: fill the README's figures from the committed metrics, or check that they match.

Every figure a run measured sits in README.md inside a generated block, either on lines of its own::

    <!-- generated:demo-depth -->
    ...
    <!-- /generated -->

or inline, inside a sentence: ``takes <!-- generated:synth-seconds -->164 s<!-- /generated --> on 2 cores``.
NAME picks a generator of :mod:`stages.readme_figures`, which reads only committed files (metrics/**/*.json,
dvc.lock, dvc.yaml, params.yaml, bench/results/*.json, reports/*.json). ``--write`` replaces the content
of every block with what its generator makes; ``--check`` changes nothing and exits 1 naming every block
whose content differs (tests/test_readme.py runs it, so a stale figure fails the test suite).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Callable

import typer

OPEN = "<!-- generated:"
CLOSE = "<!-- /generated -->"
BLOCK = re.compile(r"<!-- generated:(?P<name>[a-z0-9-]+) -->(?P<body>.*?)<!-- /generated -->", re.S)


class ReadmeError(ValueError):
    """A malformed block (unclosed, nested) or a block name no generator knows."""


@dataclass(frozen=True)
class Block:
    name: str
    start: int  # offset of the body's first character
    end: int  # offset just past the body
    body: str

    @property
    def on_own_lines(self) -> bool:
        """A block whose markers stand on lines of their own (its body starts with a newline)."""
        return self.body.startswith("\n")


def blocks(text: str) -> list[Block]:
    """The generated blocks of ``text`` in order; ReadmeError when the markers do not pair up."""
    found = [Block(m["name"], m.start("body"), m.end("body"), m["body"]) for m in BLOCK.finditer(text)]
    opened, closed = text.count(OPEN), text.count(CLOSE)
    nested = [b.name for b in found if OPEN in b.body]
    if nested or opened != len(found) or closed != len(found):
        raise ReadmeError(f"generated blocks do not pair up: {opened} '{OPEN}NAME -->', {closed} '{CLOSE}'"
                          + (f"; nested inside {nested}" if nested else ""))
    return found


def rendered(block: Block, content: str) -> str:
    """The body a block gets for ``content``: on its own lines between the markers, or inline."""
    return f"\n{content.strip(chr(10))}\n" if block.on_own_lines else content.strip()


def fill(text: str, make: Callable[[str], str]) -> tuple[str, list[str]]:
    """``(text with every block's body replaced by make(name), names of the blocks whose body changed)``."""
    out, stale, last = [], [], 0
    for block in blocks(text):
        body = rendered(block, make(block.name))
        if body != block.body:
            stale.append(block.name)
        out += [text[last:block.start], body]
        last = block.end
    return "".join(out + [text[last:]]), stale


def readme(
    check: Annotated[bool, typer.Option("--check", help="Change nothing; exit 1 if a block differs from the "
                                        "figures the committed files give.")] = False,
    write: Annotated[bool, typer.Option("--write", help="Rewrite every generated block of the README.")] = False,
    path: Annotated[Path, typer.Option("--readme", help="The markdown file with the generated blocks.")] = Path(
        "README.md"),
    root: Annotated[Path, typer.Option(help="Repository root whose metrics/, dvc.lock, params.yaml, bench/results/ "
                                       "and reports/ feed the figures.")] = Path("."),
) -> None:
    """Fill (--write) or check (--check) the figures of README.md: every `<!-- generated:NAME -->` ...
    `<!-- /generated -->` block is made from the committed metrics (stages/readme_figures.py says which file
    each NAME reads). After `dvc repro`, `promptmono readme --write` brings every figure up to date."""
    from stages.common import fail
    from stages.readme_figures import FigureError, Sources, make_figure

    if check == write:
        fail("pass exactly one of --check and --write")
    sources = Sources(root)
    try:
        text, stale = fill(path.read_text(encoding="utf-8"), lambda name: make_figure(name, sources))
    except (ReadmeError, FigureError, OSError) as e:
        fail(f"{path}: {e}")
    if check:
        if stale:
            fail(f"{path}: {len(stale)} generated block(s) differ from the committed metrics: {', '.join(stale)} "
                 "(run `promptmono readme --write`)")
        typer.echo(f"{path}: every generated block matches the committed metrics")
        return
    if stale:
        from pipeline.utils.atomic import atomic_write_text

        atomic_write_text(path, text)
    typer.echo(f"{path}: {len(stale)} block(s) rewritten" + (f": {', '.join(stale)}" if stale else ""))
