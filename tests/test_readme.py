"""The README's Python example runs as written."""

import re
from pathlib import Path

import pytest

from conftest import DEV_DATA

ROOT = Path(__file__).resolve().parents[1]


def test_readme_python_example_runs(monkeypatch):
    if not DEV_DATA.exists():
        pytest.skip("development data not found")
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has a Python example"
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    model, image, batch = namespace["model"], namespace["image"], namespace["batch"]
    assert image.shape == model.image_shape
    assert batch.shape == (model.m, 4)
