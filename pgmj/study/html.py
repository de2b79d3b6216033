"""``report.html``: the study's report.md as one page, with its videos playing inline.

    from pgmj.study import html
    html.write(Path("reports/quick/report.md"))  # -> reports/quick/report.html

The Markdown is converted by Python-Markdown (tables, fenced code, heading ids).
A link whose target is a video file (``.mp4``, ``.webm``) becomes a
``<video controls>`` element in place, so each video sits beside the table or
plot it illustrates; images stay images. The page is self-contained apart
from the report's own files, which it links relatively: its style is inline,
and nothing is fetched from the network. Written atomically.
"""

import html as html_escape
import re
from pathlib import Path

VIDEO_SUFFIXES = {".mp4": "video/mp4", ".webm": "video/webm"}

STYLE = """
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 70rem; margin: 2rem auto;
       padding: 0 1rem; color: #1b1b1b; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.55rem; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
img, video { max-width: 100%; height: auto; display: block; margin: 0.6rem 0; }
video { max-width: 40rem; background: #000; }
code, pre { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 0.9em; background: #f6f6f6; }
pre { padding: 0.6rem; overflow-x: auto; }
figure.video { margin: 0.6rem 0; }
figure.video figcaption { font-size: 0.9em; color: #555; }
"""

_VIDEO_LINK = re.compile(r'<a href="(?P<href>[^"]+)">(?P<text>.*?)</a>')


def _videos_inline(body: str) -> str:
    """Each link to a video file becomes a <video> element with the link's text as its caption."""

    def replace(match):
        href = html_escape.unescape(match.group("href"))
        suffix = Path(href.split("?")[0]).suffix.lower()
        if suffix not in VIDEO_SUFFIXES or "://" in href:
            return match.group(0)
        source = html_escape.escape(href, quote=True)
        return (f'<figure class="video"><video controls muted loop preload="metadata">'
                f'<source src="{source}" type="{VIDEO_SUFFIXES[suffix]}"></video>'
                f'<figcaption>{match.group("text")} (<a href="{source}">file</a>)</figcaption></figure>')

    return _VIDEO_LINK.sub(replace, body)


def render(markdown_text: str, title: str = "pgmj study") -> str:
    """The whole HTML page for a report's Markdown."""
    import markdown

    body = markdown.markdown(markdown_text, extensions=["tables", "fenced_code", "toc", "sane_lists"],
                             output_format="html")
    body = _videos_inline(body)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html_escape.escape(title)}</title>\n"
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<style>{STYLE}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n")


def write(report_md: Path) -> Path:
    """Writes ``report.html`` beside `report_md`; returns its path."""
    from pgmj.training.files import atomic_write_text

    report_md = Path(report_md)
    text = report_md.read_text(encoding="utf-8")
    first = next((line.lstrip("# ").strip() for line in text.splitlines() if line.startswith("#")), "pgmj study")
    path = report_md.with_suffix(".html")
    atomic_write_text(path, render(text, title=first))
    return path
