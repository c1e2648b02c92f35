"""The numbered passages of README.md and docs/ are what `python docs/generate.py` measures now."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _generate():
    spec = importlib.util.spec_from_file_location("docs_generate", ROOT / "docs" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_stale_number_is_caught_and_rewritten(tmp_path, capsys):
    gen = _generate()
    page = tmp_path / "plant.md"
    text = (ROOT / "docs" / "plant.md").read_text()
    assert "<!-- nf-pin:generated plant-limits-two-link -->" in text
    assert gen.main(["--check", "--only", "plant-limits-two-link", str(ROOT / "docs" / "plant.md")]) == 0
    page.write_text(text.replace("saturated 26.6 %", "saturated 25 %"))
    assert gen.main(["--check", "--only", "plant-limits-two-link", str(page)]) == 1
    assert "out of date: plant-limits-two-link" in capsys.readouterr().out
    assert gen.main(["--only", "plant-limits-two-link", str(page)]) == 0 and page.read_text() == text
    page.write_text("<!-- nf-pin:generated no-such -->\nx\n<!-- nf-pin:end -->\n")
    with pytest.raises(SystemExit, match="unknown generator 'no-such'"):
        gen.main(["--check", str(page)])


@pytest.mark.slow  # every generator: about a minute
def test_every_generated_passage_is_up_to_date():
    assert _generate().main(["--check"]) == 0
