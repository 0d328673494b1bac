"""How the report writes a number of the run: looked up in the summary by its dotted path, formatted, and
tagged with that path (``<span class="v" data-src="PATH" data-fmt="FMT">``), for the page and the claims."""

from __future__ import annotations

import html
import math

__all__ = ["fmt_value", "lookup", "value"]


def lookup(summary: dict, path: str):
    """The value at a dotted ``path`` of the summary (list indices as integers)."""
    node = summary
    for part in path.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def fmt_value(v, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, str):
        return v
    return format(v, fmt) if fmt else str(v)


def value(summary: dict, path: str, fmt: str = "") -> str:
    """A number of the run, tagged with where it comes from."""
    try:
        v = lookup(summary, path)
    except (KeyError, IndexError, TypeError):
        v = None
    return (f'<span class="v" data-src="{html.escape(path)}" data-fmt="{html.escape(fmt)}">'
            f'{html.escape(fmt_value(v, fmt))}</span>')
