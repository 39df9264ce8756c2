"""Help texts as plain text: no reStructuredText markup, paragraphs kept, defaults shown.

The command modules take their ``--help`` description from their module docstring, which
is written for the documentation (``hexaid report LOG``, :func:`hexaid.report.build_report`).
:class:`PlainHelpFormatter` shows it as plain text: double backquotes and Sphinx roles are
dropped (``hexaid report`` -> hexaid report, :func:`x` -> x), ``%%`` becomes ``%``,
paragraphs stay paragraphs, and an option whose help does not say its default gets
``(default: X)``.
"""

from __future__ import annotations

import argparse
import re
import textwrap

__all__ = ["PlainHelpFormatter", "plain_text", "use_plain_help"]

_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")
_TICK = re.compile(r"(?<![`\w])`([^`]+)`(?![`\w])")


def plain_text(text: str) -> str:
    """``text`` without reStructuredText markup.

    Examples
    --------
    >>> plain_text("``hexaid report LOG`` calls :func:`~hexaid.report.build_report`; 5 %%")
    'hexaid report LOG calls hexaid.report.build_report; 5 %'
    """
    text = _ROLE.sub(r"\1", text)
    text = _LITERAL.sub(r"\1", text)
    text = _TICK.sub(r"\1", text)
    return text.replace("%%", "%")


class PlainHelpFormatter(argparse.HelpFormatter):
    """argparse formatter: plain text, paragraphs kept, every default shown."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        paras = re.split(r"\n\s*\n", textwrap.dedent(plain_text(text)).strip())
        return "\n\n".join(textwrap.fill(" ".join(p.split()), width, initial_indent=indent,
                                         subsequent_indent=indent) for p in paras)

    def _get_help_string(self, action: argparse.Action) -> str:
        h = plain_text(action.help or "")
        d = action.default
        if ("default" not in h and action.option_strings and d is not None
                and d is not False and d is not argparse.SUPPRESS
                and action.nargs != 0):
            h += " (default: %(default)s)"
        return h.replace("%", "%%").replace("%%(default)s", "%(default)s")


def use_plain_help(parser: argparse.ArgumentParser) -> None:
    """Give ``parser`` and every subparser under it :class:`PlainHelpFormatter`."""
    parser.formatter_class = PlainHelpFormatter
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sp in a.choices.values():
                use_plain_help(sp)
