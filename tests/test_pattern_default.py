"""relume's default on a rig that shows light patterns: the multiplexing check decides between
patterns (optical Arnoldi with the dual setup, Hadamard without) and columns and rows, every image
counted, and a checkpoint keeps the verdict."""

import numpy as np
import pytest

from relume.capture.checkpoint import AcquisitionState, load_checkpoint, save_checkpoint
from relume.capture.rigs import MatrixRig
from relume.capture.target_loop import acquire_to_target
from relume.core.metrics import model_relative_error
from relume.core.multiplexing import MultiplexingCheck, check_patterns, multiplexing_check, multiplexing_gain
from relume.errors import InputError
from relume.evaluation.synthetic import NoisyRig, synthetic_transport

LIGHTS = (16, 16)


@pytest.fixture(scope="module")
def transport():
    return np.asarray(synthetic_transport(image_shape=(12, 16, 3), light_shape=LIGHTS, rank=8), dtype=np.float64)


class ProportionalRig:
    """Every image with noise a share of its own value (a render's Monte Carlo noise), undeclared."""

    def __init__(self, T, share=0.3, seed=0):
        self.rig, self.share, self.rng = MatrixRig(T), share, np.random.default_rng(seed)
        self.image_shape, self.light_shape = self.rig.image_shape, self.rig.light_shape
        self.n_lights, self.n_pixels = self.rig.n_lights, self.rig.n_pixels
        self.pattern_images = 0

    def _noisy(self, x):
        return np.maximum(x * (1 + self.share * self.rng.standard_normal(x.shape)), 0).astype(np.float32)

    def columns(self, lights):
        return self._noisy(self.rig.columns(lights))

    def rows(self, pixels):
        return self._noisy(self.rig.rows(pixels))

    def patterns(self, X):
        self.pattern_images += len(X)
        return self._noisy(self.rig.patterns(X))


def test_the_check_measures_the_gain_of_each_noise_model():
    rng = np.random.default_rng(0)
    n, m = 256, 4000
    b = (rng.random(n) < 0.5).astype(float)
    P = check_patterns((16, 16), [3, 9], b.reshape(16, 16)).reshape(4, n)
    T = rng.random((m, n))
    clean_p, clean_c = P @ T.T, T[:, [3, 9]].T
    sigma = 0.05
    additive = multiplexing_check(clean_p + sigma * rng.standard_normal(clean_p.shape),
                                  clean_c + sigma * rng.standard_normal(clean_c.shape), n)
    assert additive.bright_noise == pytest.approx(sigma, rel=0.05) and additive.dim_noise == pytest.approx(sigma, rel=0.05)
    assert additive.gain == pytest.approx((n + 1) / (2 * np.sqrt(n)), rel=0.1) and additive.multiplex
    share = 0.05
    proportional = multiplexing_check(clean_p * (1 + share * rng.standard_normal(clean_p.shape)),
                                      clean_c * (1 + share * rng.standard_normal(clean_c.shape)), n)
    assert proportional.gain < 1 and not proportional.multiplex
    exact = multiplexing_check(clean_p, clean_c, n)
    assert np.isnan(exact.gain) and not exact.multiplex
    assert multiplexing_gain(0.0, 1.0, n) == np.inf
    assert MultiplexingCheck.from_record(additive.record()) == additive


def test_check_patterns_refuse_a_probe_that_is_not_binary():
    with pytest.raises(InputError, match="probe must be a binary pattern"):
        check_patterns((4, 4), [0, 1], np.full((4, 4), 0.5))
    with pytest.raises(InputError, match="two distinct light indices"):
        check_patterns((4, 4), [2, 2], np.eye(4))


def test_default_multiplexes_under_additive_noise_and_counts_every_image(transport):
    lines = []
    a = acquire_to_target(NoisyRig(transport, 0.3 * float(np.sqrt(np.mean(transport ** 2))), seed=1), max_images=100,
                          stop_on_estimate=False, progress=lines.append)
    model = a.model
    assert model.method == "arnoldi" and a.images == 100 and model.images <= 100  # the dual setup: optical Arnoldi
    assert model.info["multiplexing"]["gain"] > 1 and lines[0].startswith("multiplexing check")
    err = model_relative_error(model, transport.reshape(-1, 256))
    lo, hi = model.estimated_error_interval
    assert lo < err < hi  # the probes' interval covers the true error (0.057-0.074 around 0.062 here)
    assert 0.5 * err < model.estimated_error < 2.0 * err


class LightPatternsOnly:
    """A noisy camera rig without the dual setup: columns, rows and light patterns, no pixel patterns."""

    def __init__(self, rig):
        self.rig, self.image_shape, self.light_shape = rig, rig.image_shape, rig.light_shape
        self.n_lights, self.n_pixels = rig.n_lights, rig.n_pixels

    def columns(self, lights):
        return self.rig.columns(lights)

    def rows(self, pixels):
        return self.rig.rows(pixels)

    def patterns(self, X):
        return self.rig.patterns(X)


def test_without_the_dual_setup_the_default_multiplexes_with_hadamard_and_stops_at_the_target(transport):
    rig = LightPatternsOnly(NoisyRig(transport, 0.3 * float(np.sqrt(np.mean(transport ** 2))), seed=2))
    a = acquire_to_target(rig, max_images=200, target_error=0.3, batch=10)
    assert a.model.method == "hadamard" and a.stopped == "target-error" and a.images < 200
    assert a.model.estimated_error <= 0.3 and a.history[-1].estimated_error == a.model.estimated_error


def test_default_keeps_columns_and_rows_where_noise_grows_with_the_light(transport):
    rig = ProportionalRig(transport)
    a = acquire_to_target(rig, max_images=40, stop_on_estimate=False)
    assert a.model.method != "hadamard" and rig.pattern_images == 4
    assert a.images == 40 and a.rows + a.cols == 36 and a.extra_images == 4
    assert a.model.info["multiplexing"]["gain"] < 1


def test_a_declared_rig_is_not_checked(transport):
    a = acquire_to_target(MatrixRig(transport), max_images=40, stop_on_estimate=False)
    assert a.images == a.rows + a.cols == 40 and "multiplexing" not in a.model.info


def test_a_checkpoint_keeps_the_check_and_its_images(transport, tmp_path):
    states = []
    rig = ProportionalRig(transport, seed=3)
    acquire_to_target(rig, max_images=60, stop_on_estimate=False, on_iteration=lambda it, st: states.append(st))
    first = states[0]
    assert first.pattern_check is not None
    path = tmp_path / "ck.npz"
    save_checkpoint(path, first)
    state, _ = load_checkpoint(path)
    assert state.pattern_check == first.pattern_check
    resumed = acquire_to_target(ProportionalRig(transport, seed=4), max_images=60, stop_on_estimate=False, resume=state)
    assert resumed.images == 60 and resumed.extra_images == 4


def test_a_damaged_check_in_a_checkpoint_is_refused(transport, tmp_path):
    states = []
    acquire_to_target(ProportionalRig(transport), max_images=40, stop_on_estimate=False,
                      on_iteration=lambda it, st: states.append(st))
    bad = AcquisitionState(states[0].samples, states[0].history, {"gain": "high"})
    path = tmp_path / "bad.npz"
    save_checkpoint(path, bad)
    with pytest.raises(InputError, match="pattern_check must be a multiplexing check's record"):
        load_checkpoint(path)


def test_acquire_on_a_dataset_with_camera_noise_multiplexes_and_says_so(transport, tmp_path):
    import json

    from typer.testing import CliRunner

    from relume.cli import app
    from relume.io.datasets import save_dataset

    data = tmp_path / "T.npz"
    save_dataset(data, transport.astype(np.float32))
    out = CliRunner().invoke(app, ["acquire", "--rig", f"dataset:{data},noise=0.3,noise_seed=2", "--max-images", "60",
                                   "-o", str(tmp_path / "m.zarr"), "--json"])
    assert out.exit_code == 0, out.output
    record = json.loads(out.stdout[out.stdout.index("{"):])
    assert record["method"] == "arnoldi" and record["images"] <= 60 and record["multiplexing"]["gain"] > 1
    assert record["relative_error"] < 0.5  # against the clean transport, which the noisy rig knows
    bad = CliRunner().invoke(app, ["acquire", "--rig", f"dataset:{data},noise=-1", "-o", str(tmp_path / "n.zarr")])
    assert bad.exit_code == 2 and "noise must be a number >= 0" in bad.output


def test_with_the_dual_setup_the_default_stops_optical_arnoldi_at_the_target(transport):
    rig = NoisyRig(transport, 0.3 * float(np.sqrt(np.mean(transport ** 2))), seed=5)
    lines = []
    a = acquire_to_target(rig, max_images=200, target_error=0.2, batch=10, progress=lines.append)
    assert a.model.method == "arnoldi" and a.stopped == "target-error" and a.images < 200
    assert a.model.estimated_error <= 0.2 and a.history[-1].estimated_error == a.model.estimated_error
    assert a.images == a.model.images and any("optical Arnoldi" in line for line in lines[1:])
    assert lines[0].startswith("multiplexing check") and "capturing under optical Arnoldi's patterns" in lines[0]
    err = model_relative_error(a.model, transport.reshape(-1, 256))
    assert err < 0.3  # the target, with room for the estimate's spread over a few probes


def test_the_arnoldi_capture_stops_once_its_estimate_stops_improving(transport):
    # rank 8: past a few Krylov steps the images hold only noise; a target below what that allows
    rig = NoisyRig(transport, 0.3 * float(np.sqrt(np.mean(transport ** 2))), seed=6)
    a = acquire_to_target(rig, max_images=300, target_error=0.001, batch=10)
    assert a.model.method == "arnoldi" and a.stopped == "no-improvement" and a.images < 300
    best = min(it.estimated_error for it in a.history)
    assert a.model.estimated_error <= best * 1.5  # the best-scored steps' model, rescored on every probe


def test_a_checkpoint_on_a_noisy_dataset_records_the_noise(transport, tmp_path):
    from typer.testing import CliRunner

    from relume.capture.checkpoint import check_resume_settings, rig_identity
    from relume.capture.rigs.registry import open_rig
    from relume.cli import app
    from relume.io.datasets import save_dataset

    data = tmp_path / "T.npz"
    save_dataset(data, transport.astype(np.float32))
    # --checkpoint on a noisy dataset opens it by its path (the options are not part of it); the
    # capture multiplexes, a branch that writes no checkpoint (docs/acquisition.md)
    out = CliRunner().invoke(app, ["acquire", "--rig", f"dataset:{data},noise=0.3", "--max-images", "30",
                                   "--checkpoint", str(tmp_path / "ck.npz"), "-o", str(tmp_path / "a.zarr")])
    assert out.exit_code == 0, out.output
    assert "stopped (" in out.output and "images (" in out.output and "under patterns)" in out.output
    specs = (f"dataset:{data}", f"dataset:{data},noise=0.3", f"dataset:{data},noise=0.3,noise_seed=4")
    rms = float(np.sqrt(np.mean(transport.astype(np.float32).astype(np.float64) ** 2)))
    assert open_rig(specs[1]).rig.sigma == pytest.approx(0.3 * rms, rel=1e-6)  # noise=S is S x RMS(T)
    ids = [rig_identity(spec, open_rig(spec)) for spec in specs]
    assert "noise" not in ids[0] and ids[1]["noise"] == {"additive_rms_share": 0.3, "seed": 0}
    assert ids[0]["content"] == ids[1]["content"] == ids[2]["content"]
    check_resume_settings({"rig": ids[1]}, {"rig": rig_identity(specs[1], open_rig(specs[1]))}, "ck.npz")
    for saved, now in ((ids[1], ids[2]), (ids[0], ids[1])):
        with pytest.raises(InputError, match="must resume with the noise it was made with"):
            check_resume_settings({"rig": saved}, {"rig": now}, "ck.npz")


def test_the_check_runs_on_a_rig_of_four_lights():
    # 2x2 lights: a random probe is all-on or all-off one draw in eight; the check needs one with
    # some lights on and some off, at every seed
    rng = np.random.default_rng(3)
    T = rng.random((4, 4, 3, 2, 2)) + 0.1
    for seed in range(8):
        a = acquire_to_target(NoisyRig(T, 0.3, seed=seed), max_images=20, seed=seed, stop_on_estimate=False)
        assert a.images <= 20 and "multiplexing" in a.model.info
