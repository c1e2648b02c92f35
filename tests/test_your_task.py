"""Every Python block of docs/your_task.md runs (durations shortened to keep the test fast)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "your_task.md").read_text(), flags=re.S)


def test_recipes_are_short():
    text = (ROOT / "docs" / "your_task.md").read_text()
    for block in re.findall(r"```\w*\n(.*?)```", text, flags=re.S):
        assert len(block.strip().splitlines()) <= 20, block


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_python_recipe_runs(index, tmp_path, monkeypatch):
    from nf_pin.controllers.registry import CONTROLLERS

    monkeypatch.chdir(ROOT if "urdf/" in BLOCKS[index] else tmp_path)
    code = re.sub(r"duration=\d+(\.\d+)?", "duration=2.0", BLOCKS[index])
    code = code.replace('"comparison.png"', repr(str(tmp_path / "comparison.png")))
    before = dict(CONTROLLERS)
    try:
        exec(compile(code, f"docs/your_task.md block {index + 1}", "exec"), {"__name__": "your_task"})
    finally:
        CONTROLLERS.clear()
        CONTROLLERS.update(before)
