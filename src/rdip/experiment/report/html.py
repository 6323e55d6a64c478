"""HTML building blocks of `report.html` (rdip.experiment.report.page): escaping, tables, embedded
PNG figures, the page's stylesheet. No file access here."""

from __future__ import annotations

import base64
import html
import io

from rdip.core.errors import RdipError
from rdip.experiment.records.layout import PNG_SIGNATURE

CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif;
       margin: 1.5em auto; max-width: 1250px; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.88em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.55em; text-align: right; }
th { background: #f0f0f3; } td.l, th.l { text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
.ok { color: #0a7d28; font-weight: 600; } .bad { color: #c0161b; font-weight: 600; }
.banner { padding: 0.6em 1em; border-radius: 6px; font-size: 1.05em; margin: 0.8em 0; }
.banner.ok { background: #e3f6e8; } .banner.bad { background: #fde5e5; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #e0e0e0; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.3em; }
.note { color: #555; font-size: 0.9em; } code { background: #f3f3f3; padding: 0 0.2em; }
"""


def esc(v) -> str:
    return html.escape(str(v))


def table(head: list[str], rows: list[list], left: tuple[int, ...] = (), tid: str = "") -> str:
    """An HTML table; cells are escaped unless given as ('raw', html)."""

    def cell(tag, i, v):
        cls = ' class="l"' if i in left else ""
        text = v[1] if isinstance(v, tuple) and v[0] == "raw" else esc(v)
        return f"<{tag}{cls}>{text}</{tag}>"

    ident = f' id="{tid}"' if tid else ""
    out = [f"<table{ident}>", "<tr>" + "".join(cell("th", i, h) for i, h in enumerate(head))]
    for r in rows:
        out.append("<tr>" + "".join(cell("td", i, v) for i, v in enumerate(r)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def png_data_uri(data: bytes) -> str:
    if not data.startswith(PNG_SIGNATURE):
        raise RdipError("not a PNG image")
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def figure(fid: str, data: bytes | None, caption: str, missing: str = "") -> str:
    if data is None:
        return f'<p class="note" id="{fid}-missing">{esc(caption)}: {esc(missing)}</p>'
    return (
        f'<figure id="{fid}"><img alt="{esc(caption)}" src="{png_data_uri(data)}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def fig_png(fig, dpi: int = 100) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def num(v, fmt: str) -> str:
    """`v` formatted, or '-' when None."""
    return "-" if v is None else format(v, fmt)


def percent(v, fmt: str) -> str:
    """100 v formatted, or '-' when None."""
    return "-" if v is None else format(100 * v, fmt)


def ok_cell(flag: bool) -> tuple[str, str]:
    return ("raw", '<span class="ok">yes</span>' if flag else '<span class="bad">NO</span>')
