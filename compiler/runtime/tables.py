"""HTML tables for the notebook views (`_repr_html_`) of results and models."""
from __future__ import annotations

import html


def html_table(caption: str, header, rows, more: int = 0) -> str:
    """A small HTML table; `more` rows left out are counted in a last line."""
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
                   for row in rows)
    tail = f"<p>... and {more} more</p>" if more > 0 else ""
    return (f"<div><p>{html.escape(caption)}</p><table><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table>{tail}</div>")
