"""Help texts are markdown (`rich_markup_mode="markdown"`): keep the ``<...>`` placeholders markdown would eat.

Markdown reads ``<p>`` or ``<video stem>`` outside a code span as an HTML tag, and the help renderer drops
HTML, so ``train.profiles.<p>.size`` would print as ``train.profiles..size``. :func:`escape_placeholders`
backslash-escapes every ``<`` outside the code spans (inside a code span markdown keeps it as written);
:class:`PlaceholderSafeGroup`, the app's group class, does so for every help text of the command tree once
typer has built it, so a command's docstring and option help are written as they should read.

The same pass blanks the type column of on/off flags (``--preview/--no-preview``, ``--help``), where typer would
print ``<bool>`` beside a flag that takes no value.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

from typer.core import TyperGroup

#: a markdown code span: a run of backticks, its text, the same run of backticks
CODE_SPAN = re.compile(r"(`+)[\s\S]*?\1")
#: a ``<`` that is not escaped already
BARE_ANGLE = re.compile(r"(?<!\\)<")


def escape_placeholders(text: str | None) -> str | None:
    """``text`` with each ``<`` outside a code span written ``\\<`` (markdown's escape); code spans as they are."""
    if not text:
        return text
    parts, end = [], 0
    for span in CODE_SPAN.finditer(text):
        parts += [BARE_ANGLE.sub(r"\\<", text[end:span.start()]), span.group(0)]
        end = span.end()
    return "".join(parts + [BARE_ANGLE.sub(r"\\<", text[end:])])


def escape_command_tree(command) -> None:
    """Escape the help, short help and epilog of ``command``, the help of its parameters, and the same for every
    subcommand (in place: typer builds a fresh tree for every invocation)."""
    for attr in ("help", "short_help", "epilog"):
        setattr(command, attr, escape_placeholders(getattr(command, attr, None)))
    for param in command.params:
        if isinstance(getattr(param, "help", None), str):
            param.help = escape_placeholders(param.help)
        hide_flag_type(param)
    command.get_help_option = _help_option_without_type(command.get_help_option)
    subcommands = getattr(command, "commands", None)  # a group (typer's groups are not click.Group)
    if isinstance(subcommands, Mapping):
        for sub in subcommands.values():
            escape_command_tree(sub)


def hide_flag_type(param) -> None:
    """An on/off flag takes no value: an empty metavar keeps typer from printing ``<bool>`` in its type column."""
    if getattr(param, "is_flag", False) and not getattr(param, "count", False):
        param.metavar = ""


def _help_option_without_type(get_help_option):
    """``get_help_option`` whose ``--help`` option (built by click on demand) gets :func:`hide_flag_type`."""
    def wrapped(ctx):
        option = get_help_option(ctx)
        if option is not None:
            hide_flag_type(option)
        return option
    return wrapped


class PlaceholderSafeGroup(TyperGroup):
    """The root group of the app: its whole command tree (built before it) gets :func:`escape_command_tree`."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        escape_command_tree(self)
