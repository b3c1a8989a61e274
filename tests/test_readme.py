"""The README's Python example runs as written, on the repository's own rendered dataset."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_python_example_runs(monkeypatch, scene_dataset_path):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has a Python example"
    # The example loads one dataset by its path; it runs on the test suite's rendered one (a scene
    # of the same kind and shape, conftest.py) wherever that path points.
    code, loads = re.subn(r"load_dataset\((['\"])[^'\"]*\1\)", lambda _: f"load_dataset({str(scene_dataset_path)!r})", blocks[0])
    assert loads == 1, "the README example loads exactly one dataset by a quoted path"
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    model, image, batch = namespace["model"], namespace["image"], namespace["batch"]
    assert image.shape == model.image_shape
    assert batch.shape == (model.m, 4)
