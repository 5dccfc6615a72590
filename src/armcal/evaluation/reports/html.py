"""The HTML version of a report: its Markdown rendered (Python-Markdown, with tables) into
one self-contained HTML5 page that needs no network: no scripts, no fonts or styles from
elsewhere, the pictures as relative links to the PNG files beside it (open the folder, or
copy it whole)."""

from __future__ import annotations

import html

STYLE = """
body { font-family: sans-serif; max-width: 1200px; margin: 1em auto; padding: 0 1em;
       line-height: 1.4; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; display: block;
        overflow-x: auto; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; }
th { background: #eee; }
img { max-width: 100%; height: auto; }
code { background: #f4f4f4; }
"""


def markdown_to_html(text: str, title: str) -> str:
    """A full HTML5 document of the Markdown ``text`` titled ``title``."""
    import markdown

    body = markdown.markdown(text, extensions=["tables"], output_format="html")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{STYLE}</style>\n</head>\n"
            f"<body>\n{body}\n</body>\n</html>\n")
