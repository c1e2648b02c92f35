"""User-controlled text (robot, joint, link, spec names, titles) made safe for where it is written.

Names come from URDF files and sweep specs, so they can hold anything: markup, backticks,
newlines, terminal escape sequences. Each output context has one function here, and every writer
of that context calls it:

- :func:`terminal_text`: a line printed to a terminal (control and format characters shown as
  ``\\x1b``, ``\\n``, ``\\u202e`` escapes, so a name cannot move the cursor or fake a line);
- :func:`markdown_text` / :func:`markdown_code`: text and code spans of a Markdown file
  (CommonMark: raw HTML becomes entities, Markdown punctuation is backslash-escaped, a code span
  is fenced by more backticks than the name holds);
- :func:`html_text`: HTML text and quoted attribute values;
- :func:`script_json`: JSON inlined in an HTML ``<script>`` element (``<``, ``>``, ``&``,
  U+2028 and U+2029 as ``\\u`` escapes, so no ``</script>`` or ``<!--`` can reach the HTML parser).
"""

from __future__ import annotations

import html
import json
import re
import unicodedata

__all__ = ["terminal_text", "markdown_text", "markdown_code", "html_text", "script_json"]

#: Unicode categories that a terminal or a renderer may act on rather than show: controls (Cc:
#: NUL..US, DEL, C1 including ESC-style CSI), formats (Cf: bidi overrides, zero-width joiners),
#: line and paragraph separators (Zl, Zp), surrogates and unassigned code points.
_HIDDEN = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs", "Co", "Cn"})


def _shown(ch: str) -> str:
    code = ord(ch)
    if ch == "\n":
        return "\\n"
    if ch == "\r":
        return "\\r"
    if ch == "\t":
        return "\\t"
    return f"\\x{code:02x}" if code < 0x100 else (f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")


def terminal_text(text) -> str:
    """``text`` with every control or format character written as a visible escape (``\\x1b``, ``\\n``).

    The printed form of a user's name is then one line that moves no cursor and sets no colour;
    ordinary letters of any script are kept.
    """
    s = str(text)
    if s.isprintable():  # the common case, no copy
        return s
    return "".join(_shown(ch) if unicodedata.category(ch) in _HIDDEN else ch for ch in s)


#: ASCII punctuation that CommonMark (and GitHub's tables, strikethrough) can act on inside a line.
_MD_PUNCT = re.compile(r"([\\`*_\[\]{}()#+!|~$-])")


def markdown_text(text) -> str:
    """``text`` for the running text of a Markdown file: shown literally by any CommonMark renderer.

    Control characters become visible escapes (a newline cannot start a new block), ``&``, ``<``
    and ``>`` become HTML entities (no raw HTML, no autolink), and the punctuation Markdown acts on
    is backslash-escaped (no emphasis, link, code span, table cell break).
    """
    s = html.escape(terminal_text(text), quote=False)
    return _MD_PUNCT.sub(r"\\\1", s)


def markdown_code(text) -> str:
    """``text`` as a Markdown code span, fenced by one backtick more than its longest run of them.

    The content of a code span is shown as is (no HTML, no emphasis), so only the fence has to be
    longer than any backtick run inside; a space pads content that starts or ends with a backtick.
    An empty ``text`` gives an empty pair of backticks around a space.
    """
    s = terminal_text(text)
    longest = max((len(run) for run in re.findall(r"`+", s)), default=0)
    fence = "`" * (longest + 1)
    if not s or s.startswith("`") or s.endswith("`") or (s.startswith(" ") and s.endswith(" ")):
        s = f" {s} "
    return f"{fence}{s}{fence}"


def html_text(text) -> str:
    """``text`` for HTML text or a quoted attribute value (``& < > " '`` as entities)."""
    return html.escape(str(text), quote=True)


_SCRIPT_UNSAFE = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}


def script_json(obj, **dumps) -> str:
    """``obj`` as JSON to inline in an HTML ``<script>`` element, parsed back by ``JSON.parse``.

    ``<``, ``>``, ``&``, U+2028 and U+2029 are written as ``\\u`` escapes (inside JSON strings, the
    only place JSON has them), so neither ``</script>`` nor ``<!--`` reaches the HTML parser and the
    text is also valid JavaScript. ``dumps`` are passed to :func:`json.dumps` (default: compact,
    ``allow_nan=False``).
    """
    options = {"separators": (",", ":"), "allow_nan": False, **dumps}
    text = json.dumps(obj, **options)
    return re.sub("[<>&\u2028\u2029]", lambda m: _SCRIPT_UNSAFE[m.group(0)], text)
