"""Hostile names (robot, joints, --title) in every page nf-pin writes: shown literally, never run.

A URDF is the shipped two_link with its robot and joint names replaced by markup: an ``<img
onerror>``, a ``<script>``, backticks that would end a Markdown code span, and ``<!--<script>``
that would put the HTML parser of an inline ``<script>`` into its "escaped" state (the page's own
scripts then never run). Every injected script would set ``window.__pwned``; the pages are
opened in a real headless chromium, which must run the page's own scripts (its ready flag) and
none of the injected ones. report.md is rendered by markdown-it (CommonMark, raw HTML allowed,
as a Markdown viewer does) and opened the same way.
"""

from __future__ import annotations

import html
import json
import re
import unicodedata
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nf_pin.escape import html_text, markdown_code, markdown_text, script_json, terminal_text

SHIPPED = Path(__file__).resolve().parents[1] / "nf_pin" / "arm" / "shipped" / "two_link.urdf"

#: Each sets window.__pwned to its own tag if it ever runs.
ROBOT = "bot`<img src=x onerror=\"window.__pwned='robot'\">` <!--<script>"
JOINT1 = "<img src=x onerror=window.__pwned='j1'>"
JOINT2 = "j2<script>window.__pwned='j2'</script>``"
TITLE = "<!--<script></script><script>window.__pwned='title'</script>$\\undefinedmacro"


def hostile_urdf(path: Path) -> Path:
    """two_link.urdf with the robot and joint names replaced by :data:`ROBOT`, :data:`JOINT1`, :data:`JOINT2`."""
    text = SHIPPED.read_text()
    for old, new in (('robot name="two_link"', ROBOT), ('joint name="joint1"', JOINT1),
                     ('joint name="joint2"', JOINT2)):
        assert text.count(old) == 1
        text = text.replace(old, old.split('"')[0] + '"' + html.escape(new, quote=True) + '"')
    path.write_text(text)
    return path


# ---------------------------------------------------------------------- the functions, on any text
_TEXT = st.text(st.characters(codec="utf-8"), max_size=60) | st.sampled_from(
    [ROBOT, JOINT1, JOINT2, TITLE, "`", "``a``", " ` ", "\u2028</script>\u2029", "a\nb\x1b[2J\r", "\u202egnp.exe"])


@settings(max_examples=300, deadline=None)
@given(_TEXT)
def test_script_json_has_no_markup_and_round_trips(text):
    out = script_json({"name": text, "list": [text]})
    assert not set(out) & set("<>&\u2028\u2029")
    assert json.loads(out) == {"name": text, "list": [text]}


@settings(max_examples=300, deadline=None)
@given(_TEXT)
def test_terminal_text_is_one_line_without_controls(text):
    out = terminal_text(text)
    # no control, format, separator, surrogate, private or unassigned code point is left
    assert not [c for c in out if unicodedata.category(c)[0] == "C" or unicodedata.category(c) in ("Zl", "Zp")]
    assert terminal_text(out) == out  # printable text is kept as is
    if text.isprintable():
        assert out == text


@settings(max_examples=300, deadline=None)
@given(_TEXT)
def test_markdown_shows_the_text_literally(text):
    """Rendered by a CommonMark renderer that allows raw HTML, the text comes back as text: no element,
    no emphasis or link; a code span holds exactly the (terminal-safe) text."""
    markdown_it = pytest.importorskip("markdown_it")
    md = markdown_it.MarkdownIt("commonmark", {"html": True})
    shown = terminal_text(text)
    code = md.renderInline(f"x {markdown_code(text)} y")
    m = re.fullmatch(r"x <code>(.*)</code> y", code, flags=re.S)
    assert m, code
    if shown.strip(" "):  # (a span of spaces only is kept whole by CommonMark, padding included)
        assert html.unescape(m.group(1)) == shown
    plain = md.renderInline(f"x {markdown_text(text)} y")
    assert "<" not in plain.replace("&lt;", ""), plain  # no element of any kind
    assert html.unescape(plain) == f"x {shown} y"


def test_html_text_escapes_attribute_quotes():
    assert html_text("\"'<&>") == "&quot;&#x27;&lt;&amp;&gt;"


# ---------------------------------------------------------------------- real pages in a real browser
@pytest.fixture(scope="module")
def hostile_run(tmp_path_factory):
    """``nf-pin reproduce`` (0.2 s, pd, fig2) and ``nf-pin animate --title TITLE`` on the hostile URDF."""
    from nf_pin.cli.main import main

    tmp = tmp_path_factory.mktemp("hostile")
    urdf = hostile_urdf(tmp / "hostile.urdf")
    out = tmp / "run"
    assert main(["reproduce", "--arm", str(urdf), "--out", str(out), "--duration", "0.2", "--controllers", "pd",
                 "--scenarios", "fig2", "--quiet"]) == 0
    assert main(["animate", str(urdf), "--controller", "pd", "--duration", "0.2", "--title", TITLE,
                 "--out", str(tmp / "titled.html")]) == 0
    return tmp, out


def _injected(page) -> object:
    return page.evaluate("window.__pwned === undefined ? null : String(window.__pwned)")


@pytest.mark.slow  # reproduce + animate + three pages in chromium (~15 s)
def test_hostile_names_run_no_script_in_any_page(hostile_run):
    from browser import Chromium, find_chromium

    tmp, out = hostile_run
    markdown_it = pytest.importorskip("markdown_it")
    body = markdown_it.MarkdownIt("commonmark", {"html": True}).enable("table").render((out / "report.md").read_text())
    rendered = tmp / "report_md.html"
    rendered.write_text("<!DOCTYPE html><meta charset='utf-8'><title>report.md</title><body>" + body)
    with Chromium(find_chromium(), width=900, height=700, timeout=90) as browser:
        page = browser.open(rendered.as_uri())
        page.next_frames(3)
        assert _injected(page) is None
        assert page.evaluate("document.querySelectorAll('script, [onerror]').length") == 0
        text = page.evaluate("document.body.innerText")
        assert ROBOT in text and JOINT1 in text and JOINT2 in text  # the names, literally

        page = browser.open((out / "report.html").as_uri())
        assert page.evaluate("nfReport.ready", await_promise=True) is True  # the page's own scripts ran
        page.next_frames(3)
        assert _injected(page) is None
        assert page.evaluate("nfReport.meta.arm") == ROBOT
        options = page.evaluate("Array.from(document.querySelectorAll('#signal option')).map(o => o.textContent)")
        assert any(JOINT1 in o for o in options) and any(JOINT2 in o for o in options)
        assert page.errors == []

        for name in ("fig2.html", "../titled.html"):
            page = browser.open((out / name).resolve().as_uri())
            assert page.evaluate("nfPin.whenReady", await_promise=True) is True, name
            page.next_frames(3)
            assert _injected(page) is None, name
            assert page.errors == [], name
        assert page.evaluate("document.title") == TITLE
        assert TITLE in page.evaluate("document.getElementById('nf-pin-overlay').textContent")

