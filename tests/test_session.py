"""Capture sessions for a physical rig: a simulated capture end to end, bad images, idempotency,
and fault injection (ingest killed at random points)."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.capture.paper_loop import acquire
from relume.cli import app
from relume.errors import InputError
from relume.io.images import read_exr, write_exr
from relume.core.metrics import model_relative_error
from relume.io.models import load_model
from relume.capture.rigs import MatrixRig
from relume.capture.rigs.calibration import light_gains, save_calibration
from relume.capture.rigs.hdr import area_downsample
from relume.capture.rigs.session import Session, init_session, status
from relume.capture.rigs.session_steps import finish, ingest, plan
from relume.capture.sample_sets import rows_to_columns_scale as align_rows_to_columns
from relume.capture.rigs.simulator import SimulatedCapture
from relume.capture.rigs.registry import open_rig
from relume.evaluation.synthetic import synthetic_transport

# A synthetic matrix shaped like a render: frozen 3 % per-pixel noise (as the virtual rig's), a
# shadow, and f(T) = T^0.5 of rank 5. (With gamma0 = 0.25 the kernel lifts values 1e-6 of the
# maximum to 0.03, where 8-bit brackets hold only quantisation noise: a capture cannot reach the
# exact-structure ideal that sampling the matrix itself reaches.)
SHAPE = dict(image_shape=(12, 16, 3), light_shape=(10, 10), rank=5, shadows=1, seed=4, gamma0=0.5, noise=0.03)


@pytest.fixture(scope="module")
def T():
    return synthetic_transport(**SHAPE)


@pytest.fixture(scope="module")
def sim(T):
    return SimulatedCapture(T, seed=0)


@pytest.fixture(scope="module")
def calibration_file(sim, tmp_path_factory):
    p = tmp_path_factory.mktemp("cal") / "calibration.npz"
    save_calibration(p, sim.calibration())
    return p


def new_session(tmp_path, T, calibration_file, **kw):
    H, W, C, Ly, Lx = T.shape
    return init_session(tmp_path / "session", image=(W, H), lights=(Lx, Ly), calibration=str(calibration_file), **kw)


def run_loop(session, sim):
    while True:
        step, folder = plan(session)
        if folder is None:
            return step
        sim.capture(folder)
        ingest(session, folder)


def data_files(session):
    return sorted(p.name for p in session.data_dir.iterdir())


def test_simulated_capture_matches_sampling_the_dataset(T, sim, calibration_file, tmp_path):
    session = new_session(tmp_path, T, calibration_file)
    step = run_loop(session, sim)
    Ly, Lx = T.shape[3:]
    assert step.kind == "done" and step.reason == "threshold"
    st = status(session)
    assert st["next"]["stopped"] == "threshold" and st["iterations"][-1]["ratio"] < 0.05
    assert [it["cols"] for it in st["iterations"]] == [10 * k for k in range(1, len(st["iterations"]) + 1)]
    s = session.samples()
    truth = T.reshape(-1, Ly * Lx)
    # Columns: HDR merge of noisy 8-bit brackets, camera downsampled, light gains divided out.
    big = truth[:, s.lights] > 0.05 * truth.max()
    np.testing.assert_allclose(s.columns[big], truth[:, s.lights][big], rtol=0.1)
    # Rows: read through the homography, brought to the columns' scale on A.
    big = truth[s.row_index] > 0.05 * truth.max()
    np.testing.assert_allclose(s.rows[big], truth[s.row_index][big], rtol=0.1)
    out = tmp_path / "model.zarr"
    record = finish(session, out, gamma="paper")
    model = load_model(out)
    assert record["rows"] == len(model.pixels) and model.info["history"] == st["iterations"]
    error = model_relative_error(model, truth)
    direct = acquire(MatrixRig(T), gamma="paper", max_samples=record["cols"], eps=1e-9)
    direct_error = model_relative_error(direct.model, truth)
    assert error <= 1.5 * direct_error, (error, direct_error)


def test_simulated_capture_of_a_rendered_scene(scene_dataset, tmp_path):
    T = np.asarray(scene_dataset.T)
    sim = SimulatedCapture(T, seed=1)
    save_calibration(tmp_path / "cal.npz", sim.calibration())
    test_simulated_capture_matches_sampling_the_dataset(T, sim, tmp_path / "cal.npz", tmp_path)


def test_ingest_twice_changes_nothing_and_order_is_enforced(T, sim, calibration_file, tmp_path):
    session = new_session(tmp_path, T, calibration_file)
    step, folder = plan(session)
    sim.capture(folder)
    assert ingest(session, folder)["ingested"]
    before = {p.name: p.read_bytes() for p in session.data_dir.iterdir()}
    again = ingest(session, folder)
    assert again["ingested"] is False
    assert {p.name: p.read_bytes() for p in session.data_dir.iterdir()} == before
    # Planning again is idempotent; it now asks for rows.
    step2, folder2 = plan(session)
    assert step2.kind == "rows" and plan(session)[1] == folder2
    with pytest.raises(InputError, match="must hold pixel-"):
        ingest(session, folder2)  # nothing captured yet
    assert {p.name: p.read_bytes() for p in session.data_dir.iterdir()} == before


@pytest.mark.parametrize("fault", ["nan", "size", "corrupt", "missing", "negative"])
def test_bad_images_are_rejected_naming_the_file(T, sim, calibration_file, tmp_path, fault):
    session = new_session(tmp_path, T, calibration_file)
    step, folder = plan(session)
    sim.capture(folder)
    ingest(session, folder)
    step, folder = plan(session)
    sim.capture(folder)
    name = json.loads((folder / "batch.json").read_text())["items"][3]["name"]
    bad = folder / f"{name}.exr"
    img = read_exr(bad)
    if fault == "nan":
        img[2, 3, 1] = np.nan
        write_exr(bad, img)
    elif fault == "negative":
        img[0, 0, 0] = -1.0
        write_exr(bad, img)
    elif fault == "size":
        write_exr(bad, img[:-1])
    elif fault == "corrupt":
        bad.write_bytes(bad.read_bytes()[:200])
    else:
        bad.unlink()
    before = data_files(session)
    with pytest.raises(InputError) as info:
        ingest(session, folder)
    assert name in str(info.value)
    assert data_files(session) == before and session.next_step().kind == "rows"


def test_bad_bracket_is_rejected(T, sim, calibration_file, tmp_path):
    session = new_session(tmp_path, T, calibration_file)
    step, folder = plan(session)
    sim.capture(folder)
    name = json.loads((folder / "batch.json").read_text())["items"][0]["name"]
    (folder / name / "exposure-2.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match=f"{name}/exposure-2.png"):
        ingest(session, folder)
    assert data_files(session) == []


def _ingest_child(path, folder):
    ingest(Session(path), folder)


def _ingest_killed_at(path, folder, call, name):
    """Ingest, SIGKILLing this process at the ``call``-th call of ``os.<name>``."""
    import relume.capture.rigs.session as capture

    real = getattr(os, name)
    count = {"n": 0}

    def wrapper(*args, **kwargs):
        count["n"] += 1
        if count["n"] == call:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(*args, **kwargs)

    setattr(capture.os, name, wrapper)
    ingest(Session(path), folder)


def check_intact(session, before, target):
    """The session reloads; nothing that was in is lost; every data file is complete and readable."""
    s = Session(session.path)
    now = set(p.name for p in s.data_dir.glob("batch-*.npz"))
    assert now in (before, before | {target.name})
    for p in s.data_dir.glob("batch-*.npz"):
        with np.load(p, allow_pickle=False) as z:
            for k in z.files:
                np.asarray(z[k])
    status(s)
    return s


def test_fault_injection_kill_ingest_anywhere(T, sim, calibration_file, tmp_path):
    ctx = multiprocessing.get_context("fork")
    reference = new_session(tmp_path / "ref", T, calibration_file)
    session = new_session(tmp_path, T, calibration_file)
    rng = np.random.default_rng(0)
    trials = 0
    for _ in range(2):  # a columns step and a rows step
        step, folder = plan(reference)
        sim.capture(folder)
        t0 = time.perf_counter()
        ingest(reference, folder)
        duration = time.perf_counter() - t0
        step_s, folder_s = plan(session)
        assert (step_s.batch, step_s.kind) == (step.batch, step.kind)
        shutil.rmtree(folder_s)
        shutil.copytree(folder, folder_s)
        before = set(p.name for p in session.data_dir.glob("batch-*.npz"))
        target = session.data_file(step.batch, step.kind)
        # Kills at random times during the ingest ...
        for _ in range(12):
            p = ctx.Process(target=_ingest_child, args=(session.path, folder_s))
            p.start()
            time.sleep(rng.uniform(0, 1.2 * duration))
            os.kill(p.pid, signal.SIGKILL)
            p.join()
            check_intact(session, before, target)
            trials += 1
        # ... and exactly at each step of the commit: before/after each fsync and the rename.
        for name, calls in (("fsync", 3), ("replace", 2)):
            for call in range(1, calls + 1):
                p = ctx.Process(target=_ingest_killed_at, args=(session.path, folder_s, call, name))
                p.start()
                p.join()
                check_intact(session, before, target)
                trials += 1
        # Whatever happened, ingesting again completes and gives what an uninterrupted ingest gave.
        ingest(Session(session.path), folder_s)
        ref_file = reference.data_file(step.batch, step.kind)
        got_file = session.data_file(step.batch, step.kind)
        with np.load(ref_file) as a, np.load(got_file) as b:
            for k in a.files:
                if k != "iteration":
                    np.testing.assert_array_equal(a[k], b[k])
    assert trials >= 20
    assert not list(session.data_dir.glob(".*.tmp"))


def test_session_rig_replays_the_loop(T, sim, calibration_file, tmp_path):
    session = new_session(tmp_path, T, calibration_file)
    run_loop(session, sim)
    opened = open_rig(f"session:{session.path}")
    result = acquire(opened.rig, gamma="paper")
    s = session.samples()
    assert np.array_equal(result.samples.lights, s.lights) and np.array_equal(result.samples.pixels, s.pixels)
    assert result.stopped == "threshold"


def test_light_gains_interpolate_the_coarse_grid(sim, calibration_file):
    from relume.capture.rigs.calibration import light_centres, load_calibration

    cal = load_calibration(calibration_file)
    g = light_gains(cal, (10, 10))
    want = sim.true_gain(light_centres((10, 10))) * (cal.gains[0, 0] / sim.true_gain(np.array([0.0, 0.0])))
    np.testing.assert_allclose(g, want, rtol=0.03)  # bilinear truth; 3 %: bracket noise in the patches


def test_alignment_and_downsampling_are_exact_on_exact_data():
    rng = np.random.default_rng(0)
    columns = rng.random((4 * 3, 5))  # 4 pixels, C=3, 5 lights
    rows_true = rng.random((2 * 3, 9))
    pixels, lights = np.array([1, 3]), np.array([0, 2, 4, 6, 8])
    rows_true[:, lights] = columns[(pixels[:, None] * 3 + np.arange(3)).ravel()]
    scale = np.array([2.0, 0.5, 4.0])
    measured = (rows_true.reshape(2, 3, 9) / scale[None, :, None]).reshape(6, 9)
    np.testing.assert_allclose(align_rows_to_columns(columns, measured, pixels, lights, 3), scale)
    img = rng.random((4, 6, 3)).astype(np.float32)
    big = np.repeat(np.repeat(img, 3, 0), 3, 1)
    np.testing.assert_allclose(area_downsample(big, (6, 4)), img, rtol=1e-6)


def test_cli_session_flow(T, sim, calibration_file, tmp_path):
    runner = CliRunner()
    H, W, C, Ly, Lx = T.shape
    d = tmp_path / "s"
    res = runner.invoke(app, ["capture", "init", str(d), "--image", f"{W}x{H}", "--lights", f"{Lx}x{Ly}",
                              "--calibration", str(calibration_file), "--max-samples", "20"])
    assert res.exit_code == 0, res.output
    for _ in range(10):
        res = runner.invoke(app, ["capture", "plan", str(d)])
        assert res.exit_code == 0, res.output
        if not res.stdout.strip():
            break
        folder = Path(res.stdout.strip())
        spec = json.loads((folder / "batch.json").read_text())
        if spec["kind"] == "columns":
            assert all((folder / it["pattern"]).is_file() for it in spec["items"])
        sim.capture(folder)
        res = runner.invoke(app, ["capture", "ingest", str(d), str(folder), "--json"])
        assert res.exit_code == 0, res.output
        assert json.loads(res.stdout)["ingested"] is True
    res = runner.invoke(app, ["capture", "status", str(d), "--json"])
    st = json.loads(res.stdout)
    assert st["cols"] <= 20 and st["next"]["kind"] == "done"
    out = tmp_path / "m.zarr"
    res = runner.invoke(app, ["capture", "finish", str(d), "-o", str(out), "--gamma", "paper", "--json"])
    assert res.exit_code == 0, res.output
    assert load_model(out).rows.shape[1] == Lx * Ly
    for args, needle in ((["capture", "status", str(tmp_path / "none")], "capture session folder"),
                         (["capture", "init", str(tmp_path / "x"), "--image", "0x3", "--lights", "4x4"], "--image"),
                         (["capture", "ingest", str(d), str(tmp_path)], "batch.json")):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and needle in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_cli_acquire_on_a_session_uses_its_settings(T, sim, calibration_file, tmp_path):
    session = new_session(tmp_path, T, calibration_file, batch=7, seed=3)
    run_loop(session, sim)
    res = CliRunner().invoke(app, ["acquire", "--rig", f"session:{session.path}", "--gamma", "paper",
                                   "-o", str(tmp_path / "m.zarr"), "--json"])
    assert res.exit_code == 0, res.output
    record = json.loads(res.stdout)
    assert record["stopped"] == "threshold" and record["relative_error"] is None
    assert [it["cols"] for it in record["iterations"]] == [it["cols"] for it in status(session)["iterations"]]
    assert record["cols"] % 7 == 0 or record["cols"] == 99


def test_dual_camera_brackets_calibrate_their_own_response(T, calibration_file, tmp_path):
    # Rows as 8-bit brackets: the session calibrates the dual camera's response from the first rows
    # batch (the calibration file has none), keeps it, and the rows still align to the columns.
    sim = SimulatedCapture(T, seed=2, dual_brackets=True)
    session = new_session(tmp_path, T, calibration_file, max_samples=20)
    run_loop(session, sim)
    assert (session.data_dir / "response-dual.npy").is_file()
    s = session.samples()
    truth = T.reshape(-1, T.shape[3] * T.shape[4])[s.row_index]
    big = truth > 0.05 * truth.max()
    # Measured median deviation 0.3 % (90th percentile 0.7 %): 0.5 DN noise at 100-250 DN; 2 % leaves seed margin.
    assert np.median(np.abs(s.rows[big] / truth[big] - 1)) < 0.02


# ---- a session is never an output's victim (issue 30, items 1 and 3) -------------------------------

def session_tree(path: Path) -> dict:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(Path(path).rglob("*")) if p.is_file()}


@pytest.fixture
def one_batch(T, sim, calibration_file, tmp_path, monkeypatch):
    """A session ``S`` (in the working folder) holding one complete batch (its columns and rows)."""
    session = init_session(tmp_path / "S", image=(T.shape[1], T.shape[0]), lights=(T.shape[4], T.shape[3]),
                           calibration=str(calibration_file), max_samples=40)
    for _ in range(2):
        step, folder = plan(session)
        sim.capture(folder)
        ingest(session, folder)
    monkeypatch.chdir(tmp_path)
    return session


@pytest.mark.parametrize("out", ["S/data", "S/capture", "S/session.json", "S/calibration.npz", "S/model.zarr", "S/data/m.zarr"])
@pytest.mark.parametrize("force", [False, True])
def test_no_output_inside_the_session_it_reads(one_batch, out, force):
    before = session_tree(one_batch.path)
    for command in (["capture", "finish", "S", "-o", out, "--gamma", "paper"],
                    ["acquire", "--rig", "session:S", "--gamma", "paper", "-o", out]):
        r = CliRunner().invoke(app, command + (["--force"] if force else []))
        assert r.exit_code == 2, r.output
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "must not be an input" in lines[0] and "inside the input folder" in lines[0], lines
        assert "--force" not in lines[0].split("must not be")[1]  # no advice to force what is never allowed
    assert session_tree(one_batch.path) == before
    st = CliRunner().invoke(app, ["capture", "status", "S", "--json"])
    assert json.loads(st.stdout)["next"]["batch"] == 2


def test_plan_never_replaces_a_users_batch_file_or_pattern(one_batch):
    step, folder = plan(one_batch)
    spec_file = folder / "batch.json"
    plan(one_batch)  # the same plan again: nothing changes
    mine = b'{"my": "own plan"}'
    spec_file.write_bytes(mine)
    r = CliRunner().invoke(app, ["capture", "plan", "S"])
    assert r.exit_code == 2 and "batch.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.output
    assert spec_file.read_bytes() == mine
    spec_file.unlink()
    pattern = sorted((folder / "patterns").iterdir())[0]
    pattern.write_bytes(b"my photo")
    r = CliRunner().invoke(app, ["capture", "plan", "S"])
    assert r.exit_code == 2 and pattern.name in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.output
    assert pattern.read_bytes() == b"my photo" and not spec_file.exists()


@pytest.mark.parametrize("link", ["capture", "capture/batch-0002-columns", "capture/batch-0002-columns/patterns"])
def test_plan_writes_nothing_through_a_link(one_batch, tmp_path, link):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "batch.json").write_text("mine\n")
    (elsewhere / "keep.txt").write_text("mine\n")
    target = one_batch.path / link
    if target.exists():
        shutil.rmtree(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.symlink_to(elsewhere, target_is_directory=True)
    before = session_tree(elsewhere)
    r = CliRunner().invoke(app, ["capture", "plan", "S"])
    assert r.exit_code == 2 and "symlink" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.output
    assert session_tree(elsewhere) == before


def test_ingest_writes_no_data_file_through_a_link(one_batch, sim, tmp_path):
    step, folder = plan(one_batch)
    sim.capture(folder)
    elsewhere = tmp_path / "elsewhere"
    shutil.move(str(one_batch.data_dir), str(elsewhere))
    one_batch.data_dir.symlink_to(elsewhere, target_is_directory=True)
    before = session_tree(elsewhere)
    with pytest.raises(InputError, match="symlink"):
        ingest(Session(one_batch.path), folder)
    assert session_tree(elsewhere) == before


def test_capture_init_keeps_a_session_holding_captures(one_batch):
    """A session with ingested batches (or a user's notes) is not replaced by init without --force."""
    before = session_tree(one_batch.path)
    cfg = json.loads((one_batch.path / "session.json").read_text())
    W, H = cfg["image"][0], cfg["image"][1]
    r = CliRunner().invoke(app, ["capture", "init", "S", "--image", f"{W}x{H}", "--lights", "4x4"])
    assert r.exit_code == 2 and "which relume did not write" in r.stderr and "--force" in r.stderr, r.output
    assert session_tree(one_batch.path) == before
