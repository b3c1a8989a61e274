"""Capture sessions under light patterns (issue 29): the plan lists the patterns and their projector
images, a simulated operator captures them (8-bit brackets of the scene under every light of a
pattern at once, through the lights' colour and intensity), the session ingests them as images and
fits the pattern model. Optical Arnoldi's session plans one pattern a step, light patterns imaged by
the prime camera and pixel patterns (the dual setup) by the dual camera."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from relume.capture.pattern_capture import capture_patterns_estimated
from relume.capture.rigs import MatrixRig
from relume.capture.rigs.calibration import save_calibration
from relume.capture.rigs.session import Session, init_session, status
from relume.capture.rigs.session_patterns import (PatternImagesRig, divide_light_gains, pattern_values_from_image,
                                                  planned_patterns, projector_image)
from relume.capture.rigs.session_steps import finish, ingest, plan
from relume.capture.rigs.simulator import SimulatedCapture
from relume.cli import app
from relume.core.metrics import model_relative_error
from relume.errors import InputError
from relume.evaluation.synthetic import synthetic_transport
from relume.io.models import load_model

# 6x8 px, 8x8 lights (a 2^3 x 2^3 grid: 64 Walsh patterns are a full set), RGB, rank 4, one shadow.
SHAPE = dict(image_shape=(6, 8, 3), light_shape=(8, 8), rank=4, shadows=1, seed=4, gamma0=0.5, noise=0.0)
PROJECTOR = (64, 48)


@pytest.fixture(scope="module")
def T():
    return synthetic_transport(**SHAPE)


@pytest.fixture(scope="module")
def flat(T):
    H, W, C = T.shape[:3]
    return T.reshape(H * W * C, -1).astype(np.float64)


@pytest.fixture(scope="module")
def sim(T):
    return SimulatedCapture(T, seed=0)


@pytest.fixture(scope="module")
def calibration_file(sim, tmp_path_factory):
    p = tmp_path_factory.mktemp("cal") / "calibration.npz"
    save_calibration(p, sim.calibration())
    return p


def pattern_session(tmp_path, calibration_file, method, images, name="session"):
    return init_session(tmp_path / name, image=(8, 6), lights=(8, 8), calibration=str(calibration_file),
                        projector=PROJECTOR, patterns=method, images=images)


def capture(session, sim):
    step, folder = plan(session)
    assert step.kind == "patterns" and folder is not None
    sim.capture(folder)
    return folder, ingest(session, folder)


def test_projector_images_show_exactly_the_planned_patterns():
    plan_ = planned_patterns("hadamard", (8, 8), 40, seed=3)
    assert plan_.patterns.shape == (40, 8, 8) and plan_.roles[0] == "all-on" and plan_.roles.count("probe") == 3
    for x in plan_.patterns:
        img = projector_image(x, PROJECTOR, 5)
        assert img.shape == (48, 64) and set(np.unique(img)) <= {0, 255}
        assert np.array_equal(pattern_values_from_image(img, (8, 8)), x)  # every dot where its light is on, none elsewhere
    comp = planned_patterns("compressive", (8, 8), 20, seed=3)
    assert comp.roles == ("all-on",) + ("bernoulli",) * 19 and np.all(comp.patterns[0] == 1)


def test_a_full_hadamard_session_recovers_the_transport(T, flat, sim, calibration_file, tmp_path):
    # 67 images: 64 Walsh patterns (a full set on 8x8 lights) and 3 probes (the held-out estimate).
    session = pattern_session(tmp_path, calibration_file, "hadamard", 67)
    folder, got = capture(session, sim)
    assert got == {"batch": 1, "kind": "patterns", "ingested": True, "images": 67, "iteration": None}
    spec = json.loads((folder / "batch.json").read_text())
    assert spec["method"] == "hadamard" and len(spec["items"]) == 67 and (folder / "patterns" / "pattern-0066.png").is_file()
    assert status(session)["next"]["kind"] == "done" and status(session)["images"] == 67
    assert plan(session) == (session.next_step(), None)  # nothing more to capture
    result = finish(session, tmp_path / "model.zarr")
    model = load_model(tmp_path / "model.zarr")
    err = model_relative_error(model, flat)
    # The decode is exact on exact images (a full set); what remains is the brackets' 8-bit noise
    # (0.5 DN) summed over the ~32 lights of each pattern and the gains' calibration, 0.031 here:
    # a few percent, and an order below the 2x variation of the lights' gains that it divides out.
    assert err < 0.1, err
    est = result["estimated_error"]
    assert result["images"] == 67 and est is not None and err / 3 < est < 3 * err  # the probes see the same noise


def test_fewer_hadamard_images_give_the_low_pass_estimate_of_a_matrix_rig(T, flat, sim, calibration_file, tmp_path):
    # 24 images: 21 Walsh patterns and 3 probes; the same decode as relume acquire --method hadamard on
    # the dataset itself (exact images), so the session's model is that one plus capture noise.
    session = pattern_session(tmp_path, calibration_file, "hadamard", 24)
    capture(session, sim)
    finish(session, tmp_path / "m.zarr")
    err = model_relative_error(load_model(tmp_path / "m.zarr"), flat)
    exact = model_relative_error(capture_patterns_estimated(MatrixRig(T), "hadamard", 24), flat)
    assert exact < err < exact + 0.1, (exact, err)


def test_a_compressive_session_fits_its_sparse_model(T, flat, sim, calibration_file, tmp_path):
    session = pattern_session(tmp_path, calibration_file, "compressive", 40)
    capture(session, sim)
    result = finish(session, tmp_path / "m.zarr")
    err = model_relative_error(load_model(tmp_path / "m.zarr"), flat)
    exact = model_relative_error(capture_patterns_estimated(MatrixRig(T), "compressive", 40), flat)
    assert err < 1.2 * exact, (exact, err)  # the same patterns and pursuit, on captured images (0.33 against 0.32)
    assert result["method"] == "compressive" and np.isfinite(result["estimated_error"])


def test_dividing_the_light_gains_is_exact_on_exact_factors():
    rng = np.random.default_rng(0)
    m_pixels, C, n, c = 10, 3, 12, 5
    cols, Q = rng.random((m_pixels * C, c)), rng.random((c, n))
    gains = 0.5 + rng.random((n, C))
    TG = cols @ Q
    T = TG.reshape(m_pixels, C, n) / gains.T[None]
    cols2, Q2 = divide_light_gains(cols, Q, gains, C)
    assert cols2.shape == (m_pixels * C, C * c) and Q2.shape == (C * c, n)
    np.testing.assert_allclose(cols2 @ Q2, T.reshape(m_pixels * C, n), rtol=1e-12)
    with pytest.raises(InputError, match="gains must be positive"):
        divide_light_gains(cols, Q, -gains, C)


def test_ingest_checks_every_image_first_and_is_idempotent(T, sim, calibration_file, tmp_path):
    session = pattern_session(tmp_path, calibration_file, "hadamard", 20)
    step, folder = plan(session)
    assert plan(session) == (step, folder)  # planning twice writes the same folder
    sim.capture(folder)
    for f in (folder / "pattern-0007").iterdir():
        f.unlink()
    (folder / "pattern-0007").rmdir()
    with pytest.raises(InputError, match="pattern-0007"):
        ingest(session, folder)
    assert not session.data_file(1, "patterns").is_file() and session.next_step().kind == "patterns"
    assert session.pattern_images() is None
    with pytest.raises(InputError, match="must have its pattern images ingested"):
        finish(session, tmp_path / "m.zarr")
    sim.capture(folder)
    assert ingest(session, folder)["ingested"] and not ingest(session, folder)["ingested"]
    rig = PatternImagesRig(session.pattern_images(), session.pattern_plan().keys, (6, 8, 3), (8, 8))
    assert rig.patterns(planned_patterns("hadamard", (8, 8), 20).patterns[:2]).shape == (2, 6, 8, 3)
    with pytest.raises(InputError, match="has not captured pattern 0"):
        rig.patterns(np.full((1, 8, 8), 0.5))


def test_a_plan_that_was_edited_is_refused(sim, calibration_file, tmp_path):
    session = pattern_session(tmp_path, calibration_file, "hadamard", 20)
    step, folder = plan(session)
    spec = json.loads((folder / "batch.json").read_text())
    spec["items"] = spec["items"][:-1]
    (folder / "batch.json").write_text(json.dumps(spec))
    with pytest.raises(InputError, match="must be the plan relume capture plan writes"):
        plan(session)
    sim.capture(folder)
    with pytest.raises(InputError, match="must list this session's 20 hadamard patterns"):
        ingest(session, folder)
    png = folder / "patterns" / "pattern-0003.png"
    assert cv2.imread(str(png), cv2.IMREAD_GRAYSCALE) is not None


@pytest.mark.parametrize("args, message", [
    (["--patterns", "arnoldi", "--images", "20"], "patterns arnoldi needs the dual setup"),
    (["--patterns", "arnoldi", "--images", "4"], "images must leave at least 2 Arnoldi images"),
    (["--patterns", "multiplexed", "--images", "20"], "patterns must be one of"),
    (["--patterns", "hadamard", "--images", "100"], "images must leave 2 to 64"),
    (["--patterns", "compressive", "--images", "4"], "images must be >= 8"),
    (["--patterns", "hadamard"], "patterns and images go together"),
])
def test_init_refuses_bad_pattern_settings(tmp_path, args, message):
    res = CliRunner().invoke(app, ["capture", "init", str(tmp_path / "s"), "--image", "8x6", "--lights", "8x8", *args])
    assert res.exit_code == 2 and message in res.output and "Traceback" not in res.output
    assert not (tmp_path / "s").exists()


def test_cli_pattern_session_flow(T, flat, sim, calibration_file, tmp_path):
    run = CliRunner().invoke
    d = str(tmp_path / "s")
    res = run(app, ["capture", "init", d, "--image", "8x6", "--lights", "8x8", "--calibration", str(calibration_file),
                    "--projector", "64x48", "--patterns", "hadamard", "--images", "30"])
    assert res.exit_code == 0, res.output
    res = run(app, ["capture", "plan", d])
    assert res.exit_code == 0, res.output
    folder = res.stdout.strip().splitlines()[-1]
    assert "batch 1 patterns" in res.output
    sim.capture(folder)
    assert run(app, ["capture", "ingest", d, folder]).exit_code == 0
    st = json.loads(run(app, ["capture", "status", d, "--json"]).stdout)
    assert st["next"]["kind"] == "done" and st["patterns"] == {"method": "hadamard", "images": 30} and st["images"] == 30
    res = run(app, ["capture", "finish", d, "-o", str(tmp_path / "m.zarr"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["method"] == "hadamard" and out["images"] == 30
    model = load_model(tmp_path / "m.zarr")
    assert model_relative_error(model, flat) < 0.5
    res = run(app, ["render", str(tmp_path / "m.zarr"), "--light", "0.3,0.6", "-o", str(tmp_path / "lit.exr")])
    assert res.exit_code == 0, res.output
    assert Session(d).patterns == {"method": "hadamard", "images": 30}


def run_arnoldi_session(session, sim, *, until=None):
    """Plan, capture and ingest an Arnoldi session's steps (all, or the first ``until``); the kinds in order."""
    kinds = []
    while until is None or len(kinds) < until:
        step, folder = plan(session)
        if folder is None:
            break
        assert plan(session) == (step, folder)  # planning twice gives the same step
        sim.capture(folder)
        assert ingest(session, folder)["ingested"] and not ingest(session, folder)["ingested"]
        kinds.append(step.kind)
    return kinds


def test_an_arnoldi_session_plans_each_pattern_from_the_images_before_it(T, flat, calibration_file, tmp_path):
    # 24 images: 21 of the iteration (light patterns, pixel patterns and their two all-on offsets)
    # and 3 probes; one step each but the probes' (one step of 3).
    sim = SimulatedCapture(T, seed=0)
    session = pattern_session(tmp_path, calibration_file, "arnoldi", 24)
    kinds = run_arnoldi_session(session, sim)
    assert kinds[0] == "light-patterns" and "pixel-patterns" in kinds and len(kinds) == 22
    st = status(session)
    assert st["images"] == 24 and st["next"]["kind"] == "done" and plan(session)[1] is None
    first = np.load(session.capture_dir(1, "light-patterns") / "patterns" / "patterns.npy")
    assert np.all(first == 1)  # the iteration starts from the all-on pattern
    png = cv2.imread(str(session.capture_dir(3, "light-patterns") / "patterns" / "pattern-0000.png"), cv2.IMREAD_GRAYSCALE)
    shown = pattern_values_from_image(png, (8, 8))
    assert shown.max() == 1.0 and len(np.unique(shown)) > 2  # a graded pattern at full range
    result = finish(session, tmp_path / "m.zarr")
    err = model_relative_error(load_model(tmp_path / "m.zarr"), flat)
    exact = model_relative_error(capture_patterns_estimated(MatrixRig(T), "arnoldi", 24), flat)
    # On exact products 24 images recover the rank-4 transport (0.002); the session adds the
    # brackets' noise and the gains' calibration (0.023 here; 0.022 when the model read the 8-bit
    # patterns as the float ones they rounded: the noise, not the rounding, sets it).
    assert exact < err < exact + 0.1, (exact, err)
    assert result["images"] == 24 and err / 3 < result["estimated_error"] < 3 * err
    # The dual camera's units (3.7 the columns') found from the products measured from both sides.
    np.testing.assert_allclose(result["dual_scales"], sim.dual_scale, rtol=0.01)  # 3.689-3.706 here


def test_an_arnoldi_session_refuses_steps_out_of_order_and_data_of_another_plan(T, calibration_file, tmp_path):
    session = pattern_session(tmp_path, calibration_file, "arnoldi", 24)
    # The all-on light pattern, the pixel pattern of its image (non-negative), then a signed light
    # pattern (over the all-on image as its offset), then the pixel side's all-on offset.
    assert run_arnoldi_session(session, SimulatedCapture(T, seed=1), until=3) == ["light-patterns", "pixel-patterns", "light-patterns"]
    step, folder = plan(session)
    assert (step.batch, step.kind) == (4, "pixel-patterns")
    assert np.all(np.load(folder / "patterns" / "patterns.npy") == 1)
    png = folder / "patterns" / "pixel-pattern-0000.png"
    shown = png.read_bytes()
    png.unlink()
    assert plan(session) == (step, folder) and png.read_bytes() == shown  # a removed pattern file is written again
    res = CliRunner().invoke(app, ["capture", "status", str(session.path)])
    assert res.exit_code == 0 and "arnoldi: 3 of 24 images captured" in res.output and "next: batch 4 pixel-patterns" in res.output
    with pytest.raises(InputError, match="not complete: it still has to capture pixel-patterns"):
        finish(session, tmp_path / "m.zarr")
    other = pattern_session(tmp_path, calibration_file, "arnoldi", 24, name="other")
    with pytest.raises(InputError, match="expects step 1 light-patterns"):
        ingest(other, folder)  # a step of another session's plan
    # Another scene (the lights mirrored): other images, so another signed light pattern at step 3.
    run_arnoldi_session(other, SimulatedCapture(np.ascontiguousarray(T[..., ::-1]), seed=2), until=3)
    session.data_file(3, "light-patterns").write_bytes(other.data_file(3, "light-patterns").read_bytes())
    with pytest.raises(InputError, match="step 3 of this Arnoldi session holds light-patterns other than"):
        session.next_step()


# ---- --patterns auto: the multiplexing check first ---------------------------------------------
def run_auto_check(session, sim):
    """Plan, capture and ingest an auto session's check; the step and its folder."""
    step, folder = plan(session)
    assert (step.batch, step.kind) == (0, "check") and plan(session) == (step, folder)
    assert sim.capture(folder) == 6
    assert ingest(session, folder)["ingested"] and not ingest(session, folder)["ingested"]
    return step, folder


def test_an_auto_session_checks_multiplexing_then_captures_what_pays(T, flat, calibration_file, tmp_path):
    # The brackets' exposure follows each image's brightness (noise grows with the light): the
    # check finds no gain and the session goes on with the loop's columns and rows.
    bracketed = pattern_session(tmp_path, calibration_file, "auto", 30, name="bracketed")
    assert status(bracketed)["next"]["kind"] == "check"
    with pytest.raises(InputError, match="still has to capture its multiplexing check"):
        finish(bracketed, tmp_path / "early.zarr")
    _, folder = run_auto_check(bracketed, SimulatedCapture(T, seed=3))
    shown = np.load(folder / "patterns" / "patterns.npy")
    assert shown.shape == (6, 8, 8) and shown[:2].sum() == 2 and np.all(shown[4] == 1)  # two lights, ..., all-on
    st = status(bracketed)
    assert not st["multiplexing"]["multiplex"] and st["multiplexing"]["gain"] < 1  # 0.08 here
    assert st["next"]["kind"] == "columns" and st["images"] == 6 and "patterns" not in st
    # A camera at a fixed exposure (read noise): the check finds the gain, and with the dual setup
    # the session becomes optical Arnoldi's on the images left (30 - 6).
    fixed = SimulatedCapture(T, seed=4, fixed_noise=0.002)
    fixed_cal = tmp_path / "fixed-calibration.npz"
    save_calibration(fixed_cal, fixed.calibration())  # the gains measured by the same camera
    session = pattern_session(tmp_path, fixed_cal, "auto", 30, name="fixed")
    run_auto_check(session, fixed)
    st = status(session)
    # noise equal in every image: the gain is (n + 1) / (2 √n) = 4.06 at 64 lights (4.31 measured)
    assert st["multiplexing"]["multiplex"] and st["multiplexing"]["gain"] == pytest.approx(65 / 16, rel=0.2)
    assert st["patterns"] == {"method": "arnoldi", "images": 24} and st["next"]["kind"] == "light-patterns"
    res = CliRunner().invoke(app, ["capture", "status", str(session.path)])
    assert res.exit_code == 0 and "the session captures under optical Arnoldi's patterns" in res.output
    assert "arnoldi: 0 of 24 images captured" in res.output
    kinds = run_arnoldi_session(session, fixed)
    assert kinds[0] == "light-patterns" and len(kinds) == 22
    result = finish(session, tmp_path / "m.zarr")
    assert result["method"] == "arnoldi" and result["images"] == 30 and result["multiplexing"]["multiplex"]
    err = model_relative_error(load_model(tmp_path / "m.zarr"), flat)
    assert err < 0.02, err  # 0.0056 here: 24 images of a rank-4 transport under read noise


def test_an_auto_session_without_the_dual_setup_multiplexes_with_hadamard(T, flat, tmp_path):
    from dataclasses import replace

    cal = tmp_path / "no-dual.npz"
    fixed = SimulatedCapture(T, seed=5, fixed_noise=0.002)
    save_calibration(cal, replace(fixed.calibration(), homography=None, correspondence=None, dual_size=(0, 0)))
    session = pattern_session(tmp_path, cal, "auto", 40)
    run_auto_check(session, fixed)
    assert session.patterns == {"method": "hadamard", "images": 34}
    folder, out = capture(session, fixed)
    assert out["ingested"] and out["batch"] == 1
    result = finish(session, tmp_path / "m.zarr")
    assert result["method"] == "hadamard" and result["images"] == 40
    # 31 Walsh patterns of 64 and 3 probes: the low-pass estimate (0.134 here)
    assert model_relative_error(load_model(tmp_path / "m.zarr"), flat) < 0.2
