"""A self-contained HTML copy of a report written in Markdown: one file, its figures embedded as data URIs, so
that it opens in a browser from any file manager and can be sent on its own.

Only the Markdown that latentctl writes is converted: headings, paragraphs, bullet lists, fenced code,
pipe tables, images on a line of their own, and inline **bold**, `code` and *emphasis*. The page reports how
many of its images decoded (`data-images-loaded` on <body>), which tests read in a headless browser.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml"}
IMAGE = re.compile(r"^!\[(?P<alt>[^\]]*)\]\((?P<src>[^)]+)\)$")

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em; line-height: 1.45;
       color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
code { background: #f3f3f3; padding: 0 0.2em; }
img { max-width: 100%; display: block; margin: 0.8em 0; }
figure { margin: 1em 0; }
figcaption { color: #555; font-size: 0.9em; }
"""

# counts the images that decoded once the page has loaded; headless browsers dump the DOM after it
SCRIPT = """
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute("data-images-total", String(imgs.length));
  document.body.setAttribute("data-images-loaded", String(ok));
});
"""


def _inline(text: str) -> str:
    """Escape text, then render `code`, **bold** and *emphasis*."""
    parts = re.split(r"(`[^`]*`)", text)
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) >= 2:
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
            continue
        s = html.escape(part)
        s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
        s = re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"<em>\1</em>", s)
        out.append(s)
    return "".join(out)


def _image(alt: str, src: str, base: Path) -> str:
    path = (base / src).resolve()
    mime = MIME.get(path.suffix.lower())
    if mime is None or not path.is_file():
        # keep the page whole: say what is missing instead of a broken image
        return f"<p><em>[figure not available: {html.escape(src)}]</em></p>"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'
            f"<figcaption>{html.escape(alt)}</figcaption></figure>")


def _table(rows: list[str]) -> str:
    cells = [[c.strip() for c in row.strip().strip("|").split("|")] for row in rows]
    header, body = cells[0], [r for r in cells[1:] if not all(set(c) <= set("-: ") for c in r)]
    out = ["<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in header) + "</tr></thead><tbody>"]
    out += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body]
    return "\n".join(out + ["</tbody></table>"])


def markdown_to_html(markdown: str, base: str | Path, title: str = "latentctl report") -> str:
    """The HTML page of `markdown` (latentctl's subset), images read relative to `base` and embedded."""
    base = Path(base)
    lines = markdown.splitlines()
    body: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            body.append("<pre>" + html.escape("\n".join(lines[i + 1:j])) + "</pre>")
            i = j + 1
            continue
        if line.startswith("|"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            body.append(_table(lines[i:j]))
            i = j
            continue
        if line.startswith("- "):
            j = i
            items = []
            while j < len(lines) and (lines[j].startswith("- ") or lines[j].startswith("  ")) and lines[j].strip():
                if lines[j].startswith("- "):
                    items.append(lines[j][2:])
                else:
                    items[-1] += " " + lines[j].strip()
                j += 1
            body.append("<ul>" + "".join(f"<li>{_inline(t)}</li>" for t in items) + "</ul>")
            i = j
            continue
        heading = re.match(r"^(#{1,6}) (.*)$", line)
        image = IMAGE.match(line.strip())
        if heading:
            n = len(heading.group(1))
            body.append(f"<h{n}>{_inline(heading.group(2))}</h{n}>")
        elif image:
            body.append(_image(image.group("alt"), image.group("src"), base))
        elif line.strip():
            j = i
            while j + 1 < len(lines) and lines[j + 1].strip() and not re.match(r"^(#|```|\||- |!\[)", lines[j + 1]):
                j += 1
            body.append("<p>" + _inline(" ".join(part.strip() for part in lines[i:j + 1])) + "</p>")
            i = j
        i += 1
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style><script>{SCRIPT}</script></head>\n"
            "<body>\n" + "\n".join(body) + "\n</body></html>\n")
