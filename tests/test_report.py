"""relume evaluate --report: figures exist and are non-empty images, the page is self-contained,
results.json is what --json prints."""

import base64
import io
import json
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.cli import app
from relume.io.datasets import save_dataset
from relume.evaluation.synthetic import synthetic_transport

FIGURES = ("fig7", "fig8", "fig9", "fig9_images", "fig10", "fig10_images", "fig12")


def _png(data: bytes) -> np.ndarray:
    import matplotlib.image

    return matplotlib.image.imread(io.BytesIO(data), format="png")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    T = synthetic_transport(image_shape=(8, 10, 3), light_shape=(6, 6), rank=3, shadows=1, seed=0)
    base = tmp_path_factory.mktemp("rep")
    save_dataset(base / "tiny.npz", T)
    out = base / "new" / "report"  # created, parents too
    res = CliRunner().invoke(app, ["evaluate", str(base / "tiny.npz"), "--sweep", "6:12:6", "--trials", "2",
                                   "--method", "kernel-nystrom,interpolation", "--report", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def test_results_json_is_what_json_prints(report):
    out, printed = report
    written = json.loads((out / "results.json").read_text())
    assert written == printed
    assert {"dataset", "results", "report"} <= set(written)
    info = written["report"]
    assert info["haar_coefficients_5pct"] >= 1
    assert info["rank_fT"] >= 1
    assert len(info["gamma_sweep"]["gamma"]) == len(info["gamma_sweep"]["relative_error"])
    # Figure 9 needs plain Nyström, which the sweep did not ask for: the report evaluates it.
    assert {r["method"] for r in info["comparison"]} == {"nystrom"}


def test_figures_are_non_empty_images(report):
    out, _ = report
    for key in FIGURES:
        img = _png((out / f"{key}.png").read_bytes())
        assert img.ndim == 3 and img.shape[0] > 50 and img.shape[1] > 50
        assert float(np.std(img[..., :3])) > 0.01  # not a blank canvas


def test_report_html_embeds_every_figure(report):
    out, _ = report
    page = (out / "report.html").read_text()
    uris = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(uris) == len(FIGURES)
    for u in uris:
        assert _png(base64.b64decode(u)).size > 0
    assert "http://" not in page and "https://" not in page  # self-contained


def test_report_over_a_file_is_an_input_error(tmp_path):
    T = synthetic_transport(image_shape=(8, 10, 3), light_shape=(6, 6), rank=3, seed=0)
    save_dataset(tmp_path / "t.npz", T)
    (tmp_path / "file").write_text("x")
    res = CliRunner().invoke(app, ["evaluate", str(tmp_path / "t.npz"), "--samples", "6", "--report", str(tmp_path / "file")])
    assert res.exit_code == 2 and "must be a folder" in res.stderr
