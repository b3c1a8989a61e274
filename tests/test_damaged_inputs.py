"""Damaged inputs for every loader (issue 13, "Every load is validated").

Each case builds a tiny valid input, damages it the way a disk, a crash, a hand edit or a hostile
user would (a chunk deleted, truncated or garbled, an attribute edited, an array replaced by a
group, a shape claimed in terabytes, a name escaping its folder), and asserts one
:class:`~relume.errors.InputError` naming the file and the rule (through the API), or one line
``relume: error: ...`` and exit code 2 (through the CLI): never a traceback, a hang, a large
allocation or a wrong image.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr
from typer.testing import CliRunner

from relume.capture.checkpoint import load_checkpoint
from relume.capture.acquisition import run_acquire
from relume.cli import app
from relume.errors import InputError
from relume.io.models import load_model, model_summary
from relume.lighting.outofcore import open_stored_model, relight_stored
from relume.lighting import load_sequence
from relume.io.datasets import load_dataset, save_dataset
from relume.evaluation.synthetic import synthetic_transport

#: A claimed image of 2e6 x 5e5 px: 12 TB for one float32 image of it, far beyond any machine.
HUGE_IMAGE = [2_000_000, 500_000, 3]


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_one_line_error(result, *needles):
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("relume: error:"), result.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def edit_json(path: Path, fn) -> None:
    d = json.loads(path.read_text())
    fn(d)
    path.write_text(json.dumps(d))


def set_attr(key, value):
    return lambda p: edit_json(p / "zarr.json", lambda d: d["attributes"].__setitem__(key, value))


def del_attr(key):
    return lambda p: edit_json(p / "zarr.json", lambda d: d["attributes"].pop(key))


def set_values(name, fn):
    def damage(p):
        a = zarr.open_group(str(p), mode="r+")[name]
        a[...] = fn(np.asarray(a[...]))
    return damage


def poke(value, at=7):
    """Set the flat element ``at`` of an array to ``value``."""
    def fn(a):
        a = a.copy()
        a.reshape(-1)[at] = value
        return a
    return fn


def replace_by_group(name):
    def damage(p):
        shutil.rmtree(p / name)
        (p / name).mkdir()
        (p / name / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}))
    return damage


def first_chunk(p: Path, name: str) -> Path:
    return sorted(f for f in (p / name / "c").rglob("*") if f.is_file())[0]


def truncate_chunk(name):
    return lambda p: first_chunk(p, name).write_bytes(first_chunk(p, name).read_bytes()[:7])


def garble_chunk(name):
    return lambda p: first_chunk(p, name).write_bytes(np.random.default_rng(0).bytes(300))


def deep_provenance(p):
    f = p / "zarr.json"
    f.write_text(f.read_text().replace('"provenance": {}', '"provenance": ' + "[" * 100_000 + "]" * 100_000))


def huge_claim(p):
    edit_json(p / "zarr.json", lambda d: d["attributes"].__setitem__("image_shape", HUGE_IMAGE))
    edit_json(p / "columns" / "zarr.json", lambda d: d.__setitem__("shape", [int(np.prod(HUGE_IMAGE)), 20]))


# ---- models -------------------------------------------------------------------------------------

MODEL_CASES = {
    "columns chunk deleted": (lambda p: first_chunk(p, "columns").unlink(), "chunk 'c/0/0' is missing"),
    "rows chunk deleted": (lambda p: first_chunk(p, "rows").unlink(), "rows must have all 1 chunks stored"),
    "columns chunk truncated": (truncate_chunk("columns"), "columns could not be decoded at chunk 'c/0/0'"),
    "coefficients chunk garbage": (garble_chunk("coefficients"), "coefficients could not be decoded"),
    "unknown codec": (lambda p: edit_json(p / "columns" / "zarr.json", lambda d: d["codecs"].__setitem__(1, {"name": "nosuch"})),
                      "array 'columns' must have readable metadata"),
    "group zarr.json garbage": (lambda p: (p / "zarr.json").write_text("{not json"), "must be a Zarr store"),
    "array zarr.json garbage": (lambda p: (p / "rows" / "zarr.json").write_text("{not json"), "array 'rows' must have readable metadata"),
    "columns replaced by a group": (replace_by_group("columns"), "'columns' must be an array, found a group"),
    "lights missing": (lambda p: shutil.rmtree(p / "lights"), "must hold an array named 'lights'"),
    "pixels float": (lambda p: edit_json(p / "pixels" / "zarr.json", lambda d: d.__setitem__("data_type", "float64")), "pixels must be int64"),
    "gamma Infinity": (set_attr("gamma", float("inf")), "gamma must be a finite number in [0.001, 1000], got inf"),
    "gamma 1e-300": (set_attr("gamma", 1e-300), "gamma must be a finite number in"),
    "gamma a string": (set_attr("gamma", "0.25"), "gamma must be a finite number"),
    "gamma missing": (del_attr("gamma"), "must have attribute 'gamma'"),
    "scale 1e-300": (set_attr("scale", 1e-300), "scale must be a finite number in"),
    "scale NaN": (set_attr("scale", float("nan")), "scale must be a finite number in"),
    "scale not the samples' maximum": (set_attr("scale", 1e-3), "must be at most the model's scale"),
    "image_shape a string": (set_attr("image_shape", "12x16"), "image_shape must be a list of 3 integers"),
    "light_shape negative": (set_attr("light_shape", [-8, -10]), "light_shape must be a list of 1 or 2 integers >= 1"),
    "image_shape changed": (set_attr("image_shape", [12, 17, 3]), "columns must have shape (612, 20)"),
    "symmetric an int": (set_attr("symmetric", 1), "symmetric must be true or false"),
    "rank a float": (set_attr("rank", 3.5), "rank must be an integer"),
    "rank above c": (set_attr("rank", 21), "rank must be <= the sampled lights"),
    "truncation a list": (set_attr("truncation", [1]), "truncation must be a string"),
    "history an object": (set_attr("history", {}), "history must be a JSON list"),
    "provenance 100k deep": (deep_provenance, "must nest JSON at most 64 levels deep"),
    "history 100 deep": (set_attr("history", json.loads("[" * 100 + "]" * 100)), "attributes must nest JSON at most 64 levels deep, got 101"),
    "version true": (set_attr("version", True), "must have format version 1, got True"),
    "format foreign": (set_attr("format", "other"), "must be a 'relume-model' store"),
    "pixel out of range": (set_values("pixels", poke(10**6, at=0)), "pixels must be in [0, 192), got 1000000"),
    "pixel negative": (set_values("pixels", poke(-1, at=0)), "pixels must be in [0, 192), got -1"),
    "pixel repeated": (set_values("pixels", lambda a: np.r_[a[:-1], a[0]]), "pixels must not repeat an index"),
    "light repeated": (set_values("lights", lambda a: np.r_[a[:-1], a[0]]), "lights must not repeat an index"),
    "NaN in columns": (set_values("columns", poke(np.nan)), "columns must be finite, found nan"),
    "negative in rows": (set_values("rows", poke(-1.0)), "rows must be non-negative"),
    "NaN in coefficients": (set_values("coefficients", poke(np.nan)), "coefficients must be finite"),
    "10.9 TiB claimed": (huge_claim, "needs 10.9 TiB in memory, more than the"),
}


@pytest.fixture(scope="module")
def pristine_model(make_stored_model):
    return make_stored_model(3)[1]


@pytest.fixture
def damaged(pristine_model, tmp_path):
    def make(damage) -> Path:
        p = tmp_path / "m.zarr"
        shutil.copytree(pristine_model, p)
        damage(p)
        return p
    return make


@pytest.mark.parametrize("case", sorted(MODEL_CASES))
def test_damaged_model_is_refused_by_every_model_loader(damaged, case):
    damage, words = MODEL_CASES[case]
    p = damaged(damage)
    with pytest.raises(InputError, match="^model '") as e:
        load_model(p)
    assert words in str(e.value)
    with pytest.raises(InputError, match="^model '") as e:
        relight_stored(open_stored_model(p), np.ones((1, 80), np.float32))
    if case != "scale not the samples' maximum":  # stream: found by the window holding the value
        assert words in str(e.value)


def test_pristine_model_loads_and_renders(pristine_model):
    """The control: the same fixture, undamaged, passes every check."""
    from relume.lighting import relight_images as relight

    model = load_model(pristine_model)
    assert json.loads(model_summary(pristine_model))["pixels"] == 20
    L = np.ones((1, 80), np.float32)
    np.testing.assert_array_equal(relight_stored(open_stored_model(pristine_model), L), relight(model, L))


def test_scale_must_be_the_samples_maximum_on_load(damaged):
    """A scale above every sample passes the stream's window check; the full load catches it."""
    p = damaged(set_attr("scale", 5.0))
    with pytest.raises(InputError, match=r"scale must be the largest sampled value .*, got 5"):
        load_model(p)


def test_huge_claim_is_refused_at_once(damaged, allocates_at_most):
    p = damaged(huge_claim)
    with allocates_at_most(64), pytest.raises(InputError, match="10.9 TiB"):  # nothing allocated, nothing read
        load_model(p)


def test_chunk_damaged_after_open_fails_in_the_streamed_read(damaged):
    """A chunk that goes bad between open and read (lazy reads) is an InputError there too."""
    p = damaged(lambda p: None)
    source = open_stored_model(p)
    first_chunk(p, "columns").write_bytes(b"\x28\xb5\x2f\xfd garbage")
    with pytest.raises(InputError, match="columns could not be decoded at chunk 'c/0/0'"):
        relight_stored(source, np.ones((1, 80), np.float32))


@pytest.mark.parametrize("case", ["columns chunk deleted", "NaN in coefficients", "gamma Infinity", "columns replaced by a group",
                                  "10.9 TiB claimed", "provenance 100k deep"])
@pytest.mark.parametrize("stream", [False, True])
def test_damaged_model_cli_render_prints_one_line(damaged, tmp_path, case, stream):
    damage, words = MODEL_CASES[case]
    out = tmp_path / "a.exr"
    result = run("render", damaged(damage), "--light", "0.5,0.5", "-o", out, *(["--stream"] if stream else []))
    assert_one_line_error(result, words)
    assert not out.exists()


# ---- datasets -----------------------------------------------------------------------------------

T_SMALL = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 10), rank=6, shadows=1, seed=3)


def zarr_dataset(p: Path) -> Path:
    """T in 3 chunks of 4 image rows (as a larger store would be), with light positions."""
    g = zarr.open_group(str(p), mode="w")
    g.create_array("T", data=T_SMALL, chunks=(4, 16, 3, 8, 10), config={"write_empty_chunks": True})
    g.create_array("light_positions", data=np.zeros((8, 10, 3)), config={"write_empty_chunks": True})
    g.attrs["description"] = "test"
    return p


def claim_shape(shape, chunks=None):
    def damage(p):
        def fn(d):
            d["shape"] = shape
            if chunks is not None:
                d["chunk_grid"]["configuration"]["chunk_shape"] = chunks
        edit_json(p / "T" / "zarr.json", fn)
    return damage


def zarr_chunk(p: Path, k: int) -> Path:
    return p / "T" / "c" / str(k) / "0" / "0" / "0" / "0"


ZARR_DATASET_CASES = {
    "chunk 2 of 3 deleted": (lambda p: zarr_chunk(p, 1).unlink(), "T must have all 3 chunks stored, chunk 'c/1/0/0/0/0' is missing"),
    "chunk truncated": (lambda p: zarr_chunk(p, 1).write_bytes(zarr_chunk(p, 1).read_bytes()[:10]), "T could not be decoded at chunk 'c/1/0/0/0/0'"),
    "chunk garbage": (lambda p: zarr_chunk(p, 2).write_bytes(b"\0" * 64), "T could not be decoded at chunk 'c/2/0/0/0/0'"),
    "unknown codec": (lambda p: edit_json(p / "T" / "zarr.json", lambda d: d["codecs"].__setitem__(1, {"name": "nosuch"})), "array 'T' must have readable metadata"),
    "zarr.json garbage": (lambda p: (p / "zarr.json").write_text("nope"), "must be a Zarr store"),
    "T replaced by a group": (replace_by_group("T"), "'T' must be an array, found a group"),
    "T missing": (lambda p: shutil.rmtree(p / "T"), "must hold an array named 'T'"),
    "T integer": (lambda p: edit_json(p / "T" / "zarr.json", lambda d: d.__setitem__("data_type", "int32")), "T must be floating point"),
    "T claims [1e6,1000,3,16,16]": (claim_shape([10**6, 1000, 3, 16, 16]), "chunks stored, chunk 'c/0/0/0/0/1' is missing"),
    "T claims one 2.8 TiB chunk": (claim_shape([10**6, 1000, 3, 16, 16], [10**6, 1000, 3, 16, 16]), "one chunk of T"),
    "NaN in T": (set_values("T", poke(np.nan, at=5 * 3840 + 5)), "T must be finite, found nan at T[5, 0, 0, 0, 5]"),  # in chunk 1
    "negative in T": (set_values("T", poke(-2.0, at=5000)), "T must be non-negative"),
    "light_positions wrong shape": (lambda p: (shutil.rmtree(p / "light_positions"), zarr.open_group(str(p), mode="r+").create_array(
        "light_positions", data=np.zeros((3, 3)))), "light_positions must have shape (8, 10, 3), got (3, 3)"),
    "light_positions NaN": (set_values("light_positions", poke(np.nan, at=0)), "light_positions must be finite"),
    "light_positions a group": (replace_by_group("light_positions"), "'light_positions' must be an array, found a group"),
    "description a list": (set_attr("description", [1]), "description must be a string"),
}


@pytest.mark.parametrize("case", sorted(ZARR_DATASET_CASES))
def test_damaged_zarr_dataset_is_refused(tmp_path, case, allocates_at_most):
    damage, words = ZARR_DATASET_CASES[case]
    p = zarr_dataset(tmp_path / "d.zarr")
    load_dataset(p)  # the control: the store loads before it is damaged
    damage(p)
    with allocates_at_most(64), pytest.raises(InputError, match="^dataset '") as e:  # the claimed 10^6 rows: not read
        load_dataset(p).matrix()
    assert words in str(e.value)


def test_zarr_chunk_damaged_after_load_fails_in_later_reads(tmp_path):
    """The dataset rig reads T lazily: a chunk garbled after the load is an InputError there."""
    from relume.capture.rigs import MatrixRig

    p = zarr_dataset(tmp_path / "d.zarr")
    ds = load_dataset(p)
    zarr_chunk(p, 1).write_bytes(b"\0" * 64)
    with pytest.raises(InputError, match="T could not be decoded at chunk 'c/1/0/0/0/0'"):
        MatrixRig(ds.T).columns([0])
    with pytest.raises(InputError, match="T could not be decoded at chunk 'c/1/0/0/0/0'"):
        MatrixRig(ds.T).rows([5 * 16])
    with pytest.raises(InputError, match="could not be decoded"):
        ds.matrix()


def test_a_gamma_the_loader_refuses_cannot_be_made(tmp_path):
    p = tmp_path / "d.npz"
    save_dataset(p, T_SMALL)
    assert_one_line_error(run("acquire", "--rig", f"dataset:{p}", "--gamma", "5000", "-o", tmp_path / "m.zarr"),
                          "gamma must be 'auto', 'paper' or a number in [0.001, 1000], got")


def write_npz_claiming(p: Path, shape) -> Path:
    """An .npz whose T.npy header claims ``shape`` over the data of T_SMALL."""
    import io
    import zipfile

    buf = io.BytesIO()
    np.lib.format.write_array(buf, T_SMALL)
    raw = buf.getvalue()
    header_len = raw.index(b"\n") + 1
    header = np.lib.format.header_data_from_array_1_0(T_SMALL)
    header["shape"] = tuple(shape)
    hb = io.BytesIO()
    np.lib.format.write_array_header_1_0(hb, header)
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("T.npy", hb.getvalue() + raw[header_len:])
    return p


def npy_bytes(a: np.ndarray) -> bytes:
    """``a`` as the bytes of a ``.npy`` file (what a user gets from ``np.save``)."""
    import io

    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


NPZ_CASES = {
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[:3000]), "could not read it"),
    "garbage": (lambda p: p.write_bytes(b"PK\x03\x04" + b"\0" * 500), "could not read it"),
    "a text file": (lambda p: p.write_text("T = [1, 2, 3]\n"), "could not read it: not a zip archive"),
    "a single .npy array": (lambda p: p.write_bytes(npy_bytes(T_SMALL)), "got a single .npy array"),
    "header claims 2.8 TiB": (lambda p: write_npz_claiming(p, (10**6, 1000, 3, 16, 16)), "claims shape (1000000, 1000, 3, 16, 16) (2.8 TiB) but holds only"),
    "T missing": (lambda p: np.savez(p, X=T_SMALL), "must hold an array named 'T'"),
    "T pickled objects": (lambda p: np.savez(p, T=np.array([object()], dtype=object)), "pickled objects are refused"),
    "T 3-D": (lambda p: np.savez(p, T=T_SMALL[..., 0, 0]), "T must have shape (H, W, C, Ly, Lx)"),
    "light_positions NaN": (lambda p: np.savez(p, T=T_SMALL, light_positions=np.full((8, 10, 3), np.nan)), "light_positions must be finite"),
    "light_positions wrong shape": (lambda p: np.savez(p, T=T_SMALL, light_positions=np.zeros((3, 3))), "light_positions must have shape"),
    "description an array": (lambda p: np.savez(p, T=T_SMALL, description=np.zeros(3)), "description must be a string"),
    "Inf in T": (lambda p: np.savez(p, T=np.where(np.arange(T_SMALL.size).reshape(T_SMALL.shape) == 9, np.inf, T_SMALL)), "T must be finite, found inf"),
}


@pytest.mark.parametrize("case", sorted(NPZ_CASES))
def test_damaged_npz_dataset_is_refused(tmp_path, case):
    damage, words = NPZ_CASES[case]
    p = tmp_path / "d.npz"
    save_dataset(p, T_SMALL)
    load_dataset(p)  # the control
    damage(p)
    with pytest.raises(InputError, match="^dataset '") as e:
        load_dataset(p)
    assert words in str(e.value)


@pytest.mark.parametrize("case", ["chunk 2 of 3 deleted", "T claims [1e6,1000,3,16,16]", "T replaced by a group"])
def test_damaged_dataset_cli_prints_one_line(tmp_path, case):
    damage, words = ZARR_DATASET_CASES[case]
    p = zarr_dataset(tmp_path / "d.zarr")
    damage(p)
    assert_one_line_error(run("acquire", "--rig", f"dataset:{p}", "--max-samples", "5", "-o", tmp_path / "m.zarr"), words)
    assert not (tmp_path / "m.zarr").exists()


# ---- checkpoints ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def two_datasets(tmp_path_factory):
    """Two datasets of one shape, different content, and a checkpoint made on the first."""
    d = tmp_path_factory.mktemp("ck")
    a, b = d / "a.npz", d / "b.npz"
    save_dataset(a, T_SMALL)
    save_dataset(b, synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 10), rank=6, shadows=1, seed=4))
    ck = d / "loop.npz"
    run_acquire(f"dataset:{a}", d / "m.zarr", max_samples=10, batch=5, gamma=1.0, checkpoint=str(ck))
    return a, b, ck


def test_checkpoint_refuses_another_dataset_of_the_same_shape(two_datasets, tmp_path):
    a, b, ck = two_datasets
    mine = tmp_path / "loop.npz"
    shutil.copy(ck, mine)
    with pytest.raises(InputError, match="must resume on the dataset it was made on") as e:
        run_acquire(f"dataset:{b}", tmp_path / "m.zarr", max_samples=10, batch=5, gamma=1.0, checkpoint=str(mine))
    assert str(a.resolve()) in str(e.value) and str(b.resolve()) in str(e.value)
    assert_one_line_error(run("acquire", "--rig", f"dataset:{b}", "--max-samples", "10", "--batch", "5", "--gamma", "1",
                              "--checkpoint", mine, "-o", tmp_path / "m2.zarr"), "must resume on the dataset it was made on")
    # The same content elsewhere is the same dataset: it resumes.
    shutil.copy(a, tmp_path / "copy.npz")
    record = run_acquire(f"dataset:{tmp_path / 'copy.npz'}", tmp_path / "m3.zarr", max_samples=10, batch=5, gamma=1.0,
                         checkpoint=str(mine))
    assert record["cols"] == 10


def checkpoint_with(ck: Path, out: Path, **changes) -> Path:
    """A copy of checkpoint ``ck`` with arrays (or ``meta`` edits, a callable on the dict) changed."""
    with np.load(ck, allow_pickle=False) as z:
        arrays = {k: np.asarray(z[k]) for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    for key, value in changes.items():
        if key == "meta":
            value(meta)
        elif value is None:
            arrays.pop(key)
        else:
            arrays[key] = value(arrays[key]) if callable(value) else value
    arrays["meta"] = np.asarray(json.dumps(meta))
    np.savez(out, **arrays)
    return out


CHECKPOINT_CASES = {
    "light out of range": (dict(lights=lambda a: np.r_[a[:-1], 80]), "lights must be in [0, 80)"),
    "light negative": (dict(lights=lambda a: np.r_[a[:-1], -1]), "lights must be in [0, 80)"),
    "light repeated": (dict(lights=lambda a: np.r_[a[:-1], a[0]]), "lights must not repeat an index"),
    "pixels float": (dict(pixels=lambda a: a.astype(np.float64) + 0.5), "pixels must be integers"),
    "NaN column": (dict(columns=lambda a: np.where(np.arange(a.size).reshape(a.shape) == 3, np.nan, a)), "columns must be finite"),
    "columns short": (dict(columns=lambda a: a[:-3]), "columns must have shape"),
    "rows missing": (dict(rows=None), "must hold rows"),
    "meta not JSON": (dict(meta=lambda m: m.clear()), "must be 'relume-acquire-checkpoint' version 1"),
    "history entry foreign": (dict(meta=lambda m: m["history"].__setitem__(0, {"x": 1})), "history entry 1 must be an iteration record"),
    "history count wrong": (dict(meta=lambda m: m["history"][-1].__setitem__("cols", 99)), "its last iteration must count its samples"),
    "image_shape a string": (dict(meta=lambda m: m.__setitem__("image_shape", "12x16")), "image_shape must be a list of 3 integers"),
}


@pytest.mark.parametrize("case", sorted(CHECKPOINT_CASES))
def test_damaged_checkpoint_is_refused(two_datasets, tmp_path, case):
    changes, words = CHECKPOINT_CASES[case]
    p = checkpoint_with(two_datasets[2], tmp_path / "ck.npz", **changes)
    with pytest.raises(InputError, match="^checkpoint '") as e:
        load_checkpoint(p)
    assert words in str(e.value)


def test_checkpoint_file_damage(two_datasets, tmp_path):
    ck = two_datasets[2]
    load_checkpoint(ck)  # the control
    (tmp_path / "t.npz").write_bytes(ck.read_bytes()[:500])
    with pytest.raises(InputError, match="must be an acquire checkpoint"):
        load_checkpoint(tmp_path / "t.npz")
    deep = checkpoint_with(ck, tmp_path / "deep.npz")
    with np.load(deep) as z:
        arrays = dict(z)
    arrays["meta"] = np.asarray("[" * 100_000 + "]" * 100_000)
    np.savez(deep, **arrays)
    with pytest.raises(InputError, match="must nest JSON at most 64 levels deep"):
        load_checkpoint(deep)


# ---- capture sessions -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def one_batch_session(tmp_path_factory):
    """A session (12x16 px, 10x10 lights) with batch 1 (columns and rows) ingested, the next
    columns batch planned and captured, and a copy of it to restore after each damage."""
    from relume.capture.rigs.calibration import save_calibration
    from relume.capture.rigs.session import init_session
    from relume.capture.rigs.session_steps import ingest, plan
    from relume.capture.rigs.simulator import SimulatedCapture

    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(10, 10), rank=5, shadows=1, seed=4, gamma0=0.5)
    sim = SimulatedCapture(T, seed=0)
    d = tmp_path_factory.mktemp("session")
    save_calibration(d / "cal.npz", sim.calibration())
    session = init_session(d / "s", image=(16, 12), lights=(10, 10), calibration=str(d / "cal.npz"), batch=4)
    for _ in range(2):
        _, folder = plan(session)
        sim.capture(folder)
        ingest(session, folder)
    step, folder = plan(session)
    assert (step.batch, step.kind) == (2, "columns")
    sim.capture(folder)
    return d / "s", folder.relative_to(d / "s")


@pytest.fixture
def session_copy(one_batch_session, tmp_path):
    src, rel = one_batch_session
    dst = tmp_path / "s"
    shutil.copytree(src, dst, symlinks=True)
    return dst, dst / rel


def edit_items(fn):
    def damage(session_dir, folder):
        edit_json(folder / "batch.json", lambda d: fn(d["items"]))
    return damage


def outside_exr_symlink(session_dir, folder):
    items = json.loads((folder / "batch.json").read_text())["items"]
    name = items[0]["name"]
    shutil.rmtree(folder / name)
    (session_dir / "elsewhere.exr").write_bytes(b"not read")
    os.symlink(session_dir / "elsewhere.exr", folder / f"{name}.exr")


def bracket_folder_symlink(session_dir, folder):
    items = json.loads((folder / "batch.json").read_text())["items"]
    a, b = items[0]["name"], items[1]["name"]
    shutil.rmtree(folder / a)
    shutil.move(str(folder / b), str(session_dir / "other"))
    os.symlink(session_dir / "other", folder / a)


def exposure_escaping(session_dir, folder):
    items = json.loads((folder / "batch.json").read_text())["items"]
    a, b = items[0]["name"], items[1]["name"]
    f = folder / a / "exposures.json"
    other = json.loads((folder / b / "exposures.json").read_text())
    f.write_text(json.dumps({f"../{b}/{k}": v for k, v in other.items()}))


SESSION_CASES = {
    "light -1": (edit_items(lambda it: it[0].__setitem__("light", -1)), "lights must be in [0, 100), got -1"),
    "light 10^6": (edit_items(lambda it: it[0].__setitem__("light", 10**6)), "lights must be in [0, 100), got 1000000"),
    "light repeated": (edit_items(lambda it: it[1].__setitem__("light", it[0]["light"])), "lights must not repeat an index"),
    "light already ingested": (None, "lights must not be ingested already"),
    "light a float": (edit_items(lambda it: it[0].__setitem__("light", 3.5)), "must have an integer 'light'"),
    "name absolute": (edit_items(lambda it: it[0].__setitem__("name", "/etc/passwd")), "must be a plain name inside"),
    "name with ..": (edit_items(lambda it: it[0].__setitem__("name", "../light-00001")), "must be a plain name inside"),
    "name repeated": (edit_items(lambda it: it[1].__setitem__("name", it[0]["name"])), "item names must be distinct"),
    "too many items": (lambda s, f: every_free_light(s, f), "must hold at most 95 lights"),
    "image a symlink out of the batch": (outside_exr_symlink, "must stay inside"),
    "bracket folder a symlink out of the batch": (bracket_folder_symlink, "must stay inside"),
    "exposures.json names ../other/": (exposure_escaping, "must be a plain name inside"),
    "exposures.json not JSON": (lambda s, f: (f / json.loads((f / "batch.json").read_text())["items"][0]["name"] / "exposures.json").write_text("{"),
                                "must be valid JSON"),
    "exposure time negative": (lambda s, f: edit_json(f / json.loads((f / "batch.json").read_text())["items"][0]["name"] / "exposures.json",
                                                      lambda d: d.__setitem__(next(iter(d)), -1)), "must be a finite number of seconds > 0"),
    "batch.json 100k deep": (lambda s, f: (f / "batch.json").write_text("[" * 100_000 + "]" * 100_000), "must nest JSON at most 64 levels deep"),
    "batch.json kind unknown": (lambda s, f: edit_json(f / "batch.json", lambda d: d.__setitem__("kind", "both")), "kind must be 'columns' or 'rows'"),
    "batch.json items missing": (lambda s, f: edit_json(f / "batch.json", lambda d: d.pop("items")), "items must be a non-empty list"),
}


def every_free_light(session_dir, folder):
    """The batch asks for every light not yet ingested (96), one more than may be taken (95)."""
    from relume.capture.rigs.session import Session

    taken, _ = Session(session_dir).taken()
    free = [j for j in range(100) if j not in set(taken.tolist())]
    edit_json(folder / "batch.json", lambda d: d.__setitem__("items", [{"light": j, "name": f"light-{j:05d}"} for j in free]))


def take_an_ingested_light(session_dir, folder):
    from relume.capture.rigs.session import Session

    taken, _ = Session(session_dir).taken()
    edit_json(folder / "batch.json", lambda d: d["items"][0].__setitem__("light", int(taken[0])))


@pytest.mark.parametrize("case", sorted(SESSION_CASES))
def test_bad_batch_is_refused_before_anything_is_committed(session_copy, case):
    from relume.capture.rigs.session import Session
    from relume.capture.rigs.session_steps import ingest

    session_dir, folder = session_copy
    damage, words = SESSION_CASES[case]
    good = {f: f.read_bytes() for f in folder.rglob("*") if f.is_file() and not f.is_symlink()}
    before = sorted(p.name for p in (session_dir / "data").iterdir())
    (damage or take_an_ingested_light)(session_dir, folder)
    with pytest.raises(InputError) as e:
        ingest(Session(session_dir), folder)
    assert words in str(e.value)
    assert sorted(p.name for p in (session_dir / "data").iterdir()) == before  # nothing committed
    # The session stays usable: with the captured files put back, the batch ingests.
    shutil.rmtree(folder)
    for f, data in good.items():
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(data)
    assert ingest(Session(session_dir), folder)["ingested"] is True


def test_bad_batch_cli_prints_one_line(session_copy):
    session_dir, folder = session_copy
    SESSION_CASES["light 10^6"][0](session_dir, folder)
    assert_one_line_error(run("capture", "ingest", session_dir, folder), "got 1000000")


SESSION_FILE_CASES = {
    "not JSON": (lambda d: "{", "must be valid JSON"),
    "100k deep": (lambda d: "[" * 100_000 + "]" * 100_000, "must nest JSON at most 64 levels deep"),
    "seed -1": (lambda d: {**d, "seed": -1}, "seed must be an integer in [0, 2^32), got -1"),
    "image a string": (lambda d: {**d, "image": "16x12"}, "image must be a list of 2 integers"),
    "batch 0": (lambda d: {**d, "batch": 0}, "batch must be an integer >= 1"),
    "eps NaN": (lambda d: json.dumps(d).replace('"eps": 0.05', '"eps": NaN'), "must be valid JSON"),
    "version 2": (lambda d: {**d, "version": 2}, "must be 'relume-capture-session' version 1"),
    "a list": (lambda d: [d], "must be a JSON object"),
}


@pytest.mark.parametrize("case", sorted(SESSION_FILE_CASES))
def test_damaged_session_json_is_refused(session_copy, case):
    from relume.capture.rigs.session import Session

    session_dir, _ = session_copy
    f = session_dir / "session.json"
    make, words = SESSION_FILE_CASES[case]
    new = make(json.loads(f.read_text()))
    f.write_text(new if isinstance(new, str) else json.dumps(new))
    with pytest.raises(InputError, match="^session file '") as e:
        Session(session_dir)
    assert words in str(e.value)
    assert_one_line_error(run("capture", "status", session_dir), words)


def test_damaged_session_data_is_refused(session_copy):
    from relume.capture.rigs.session import Session

    session_dir, _ = session_copy
    f = session_dir / "data" / "batch-0001-columns.npz"
    with np.load(f) as z:
        arrays = dict(z)
    arrays["lights"] = np.r_[arrays["lights"][:-1], 500]
    np.savez(f, **arrays)
    with pytest.raises(InputError, match="indices must be in \\[0, 100\\), got 500"):
        Session(session_dir).taken()
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(InputError, match="is damaged"):
        Session(session_dir).taken()


CALIBRATION_CASES = {
    "truncated": (lambda a, f: f.write_bytes(f.read_bytes()[:200]), "must be a .npz file, could not read it"),
    "gains strings": (lambda a, f: np.savez(f, **{**a, "gains": np.array(["a", "b"])}), "gains must hold numbers"),
    "gains NaN": (lambda a, f: np.savez(f, **{**a, "gains": a["gains"] * np.nan}), "gains must be finite and > 0"),
    "response 1-D": (lambda a, f: np.savez(f, **{**a, "response": np.ones(256)}), "response must be a positive (256, 1, C)"),
    "homography Inf": (lambda a, f: np.savez(f, **{**a, "homography": a["homography"] * np.inf}), "homography must be a finite 3x3"),
    "homography all zero": (lambda a, f: np.savez(f, **{**a, "homography": np.zeros((3, 3))}), "homography must be invertible"),
    "homography of rank 2": (lambda a, f: np.savez(f, **{**a, "homography": np.diag([1.0, 1.0, 0.0])}),
                             "homography must be invertible"),
    "homography sends the plane to infinity": (lambda a, f: np.savez(f, **{**a, "homography": np.array(
        [[1.0, 0, 0], [0, 1, 0], [-2, 0, 1]])}), "must map the light plane's unit square to finite dual-camera pixels"),
    "dual_size 3 numbers": (lambda a, f: np.savez(f, **{**a, "dual_size": np.array([1, 2, 3])}), "dual_size must be 2 integers"),
}


@pytest.mark.parametrize("case", sorted(CALIBRATION_CASES))
def test_damaged_calibration_is_refused(session_copy, case):
    from relume.capture.rigs.session import Session

    session_dir, _ = session_copy
    f = session_dir / "calibration.npz"
    with np.load(f) as z:
        arrays = dict(z)
    damage, words = CALIBRATION_CASES[case]
    damage(arrays, f)
    with pytest.raises(InputError, match="^calibration '") as e:
        Session(session_dir).calibration()
    assert words in str(e.value)


def test_capture_init_refuses_a_degenerate_homography(tmp_path):
    from relume.capture.rigs.calibration import Calibration, save_calibration

    cal = tmp_path / "cal.npz"
    save_calibration(cal, Calibration(np.ones((2, 2, 3), np.float32), homography=np.zeros((3, 3)), dual_size=(16, 12)))
    assert_one_line_error(run("capture", "init", tmp_path / "s", "--image", "16x12", "--lights", "10x10",
                              "--calibration", cal), "cal.npz", "homography must be invertible")
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("image", [(8, 6), (40, 1)])
def test_tiny_bracket_images_calibrate_and_merge(tmp_path, image):
    """Camera brackets of 8x6 px (or one row of 40): the response is calibrated from them (OpenCV's
    Debevec sampling grid of 100 points does not fit such images) and the batch is ingested."""
    from relume.capture.rigs.calibration import save_calibration
    from relume.capture.rigs.session import init_session
    from relume.capture.rigs.session_steps import ingest, plan
    from relume.capture.rigs.simulator import SimulatedCapture

    W, H = image
    T = synthetic_transport(image_shape=(H, W, 3), light_shape=(4, 4), rank=3, seed=5)
    sim = SimulatedCapture(T, camera_factor=1, seed=0)
    cal = sim.calibration()
    save_calibration(tmp_path / "cal.npz", type(cal)(cal.gains, cal.homography, None, cal.dual_size))  # no response
    session = init_session(tmp_path / "s", image=image, lights=(4, 4), calibration=str(tmp_path / "cal.npz"), batch=2)
    _, folder = plan(session)
    sim.capture(folder)
    ingest(session, folder)
    assert session.response("prime").shape == (256, 1, 3)  # calibrated from the tiny brackets, kept
    lights, _ = session.taken()
    assert lights.size == 2


def test_damaged_response_and_plan_files(session_copy):
    from relume.capture.rigs.session import Session
    from relume.capture.rigs.session_steps import plan

    session_dir, folder = session_copy
    spec = (folder / "batch.json").read_text()
    (folder / "batch.json").write_text("[" * 100_000)  # relume writes plan files whole: a damaged one is not its own
    with pytest.raises(InputError, match="batch.json' must be the plan relume capture plan writes"):
        plan(Session(session_dir))
    assert (folder / "batch.json").read_text() == "[" * 100_000
    (folder / "batch.json").unlink()  # moved away by the user: plan writes it again
    plan(Session(session_dir))
    assert (folder / "batch.json").read_text() == spec
    r = session_dir / "data" / "response-dual.npy"  # the dual camera's curve, calibrated by an earlier ingest
    np.save(r, np.ones((256, 1, 3), np.float32))
    assert Session(session_dir).response("dual").shape == (256, 1, 3)  # the control
    r.write_bytes(r.read_bytes()[:60])
    with pytest.raises(InputError, match="response-dual.npy' is damaged, could not read it"):
        Session(session_dir).response("dual")
    np.save(r, np.ones((256, 3), np.float32))
    with pytest.raises(InputError, match="must be a positive \\(256, 1, C\\) response curve"):
        Session(session_dir).response("dual")


def test_capture_init_refuses_a_negative_seed(tmp_path):
    assert_one_line_error(run("capture", "init", tmp_path / "s", "--image", "16x12", "--lights", "10x10", "--seed", "-1"),
                          "seed must be an integer in [0, 2^32), got -1")
    assert not (tmp_path / "s").exists()


# ---- sequences -------------------------------------------------------------------------------------

def sequence(tmp_path, spec) -> Path:
    p = tmp_path / "s.json"
    p.write_text(spec if isinstance(spec, str) else json.dumps(spec))
    return p


KEYS = [{"t": 0, "lights": [[0.2, 0.5]]}, {"t": 1, "lights": [[0.8, 0.5]]}]

SEQUENCE_CASES = {
    "frames 10^9": ({"frames": 10**9, "keyframes": KEYS}, "frames must be an integer in [1, 100000]"),
    "frames 1e9": ({"frames": 1e9, "keyframes": KEYS}, "frames must be an integer in [1, 100000]"),
    "frames 2.5": ({"frames": 2.5, "keyframes": KEYS}, "frames must be an integer"),
    "frames true": ({"frames": True, "keyframes": KEYS}, "frames must be an integer"),
    "frames 0": ({"frames": 0, "keyframes": KEYS}, "frames must be an integer"),
    "100k deep": ("[" * 100_000 + "]" * 100_000, "must nest JSON at most 64 levels deep"),
    "not JSON": ("{frames: 3}", "must be valid JSON"),
    "fps Infinity": ('{"fps": Infinity, "keyframes": [{"t": 0, "lights": [[0.5, 0.5]]}]}', "must be valid JSON"),
    "fps 0": ({"fps": 0, "keyframes": KEYS}, "fps must be a number in (0, 1000]"),
    "keyframe t a string": ({"keyframes": [{"t": "0", "lights": [[0.5, 0.5]]}]}, "keyframe 0 must be"),
    "keyframe light 3 numbers": ({"keyframes": [{"t": 0, "lights": [[0.5, 0.5, 1]]}]}, "keyframe 0 light 0 must be [x, y] or [x, y, r, g, b]"),
    "keyframe light 1e400": ('{"keyframes": [{"t": 0, "lights": [[1e400, 0.5]]}]}', "keyframe 0 light 0 must be"),
    "keyframe colour negative": ({"keyframes": [{"t": 0, "lights": [[0.5, 0.5, -1, 0, 0]]}]}, "colour must be non-negative"),
    "keyframes differ in lights": ({"keyframes": [KEYS[0], {"t": 1, "lights": [[0.1, 0.1], [0.2, 0.2]]}]}, "same number of lights"),
    "keyframes empty": ({"keyframes": []}, "keyframes must be a non-empty list"),
    "patterns x repeat 10^9": ({"patterns": ["a.png"] * 10, "frames_per_pattern": 10**8}, "patterns x frames_per_pattern must be an integer in [1, 100000]"),
    "both forms": ({"patterns": ["a.png"], "keyframes": KEYS}, "exactly one of"),
}


@pytest.mark.parametrize("case", sorted(SEQUENCE_CASES))
def test_bad_sequence_is_refused_before_allocating(tmp_path, case, allocates_at_most):
    spec, words = SEQUENCE_CASES[case]
    with allocates_at_most(64), pytest.raises(InputError, match="^sequence '") as e:
        load_sequence(sequence(tmp_path, spec))
    assert words in str(e.value)


def test_good_sequence_still_loads(tmp_path):
    anim = load_sequence(sequence(tmp_path, {"fps": 12, "frames": 5, "keyframes": KEYS}))
    assert len(anim.frames) == 5 and anim.frames[-1][0].x == pytest.approx(0.8)


@pytest.mark.parametrize("case", ["frames 10^9", "100k deep"])
def test_bad_sequence_cli_prints_one_line(pristine_model, tmp_path, case):
    spec, words = SEQUENCE_CASES[case]
    out = tmp_path / "a.mp4"
    assert_one_line_error(run("render", pristine_model, "--sequence", sequence(tmp_path, spec), "-o", out), words)
    assert not out.exists()


# ---- images (illumination patterns) -----------------------------------------------------------------

def png_chunk(kind: bytes, data: bytes) -> bytes:
    import struct
    import zlib

    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_claiming(width: int, height: int) -> bytes:
    """A PNG whose IHDR claims ``width x height`` RGB pixels, with one small IDAT: a valid file's frame."""
    import struct
    import zlib

    from relume.io.images import PNG_MAGIC

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (PNG_MAGIC + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", zlib.compress(bytes(100)))
            + png_chunk(b"IEND", b""))


def exr_claiming(path: Path, width: int, height: int) -> Path:
    """A small EXR written by relume, then its header's dataWindow edited to claim ``width x height``."""
    import struct

    from relume.io.images import write_exr

    write_exr(path, np.ones((4, 5, 3), np.float32))
    b = bytearray(path.read_bytes())
    at = b.index(b"dataWindow\x00box2i\x00") + len(b"dataWindow\x00box2i\x00") + 4
    struct.pack_into("<4i", b, at, 0, 0, width - 1, height - 1)
    path.write_bytes(bytes(b))
    return path


def truncated_image(path: Path) -> Path:
    from relume.io.images import write_image

    write_image(path, np.random.default_rng(0).random((64, 80, 3), dtype=np.float32))
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return path


IMAGE_CASES = {
    "PNG claims 100000x100000": (lambda p: (p.write_bytes(png_claiming(100_000, 100_000)), p)[1], "a.png",
                                 "100000x100000"),
    "PNG claims 30000x30000": (lambda p: (p.write_bytes(png_claiming(30_000, 30_000)), p)[1], "a.png", "30000x30000"),
    "EXR claims 100000x100000": (lambda p: exr_claiming(p, 100_000, 100_000), "a.exr", "100000x100000"),
    "PNG truncated": (truncated_image, "a.png", "truncated"),
    "EXR truncated": (truncated_image, "a.exr", "truncated"),
    "PNG without IEND": (lambda p: (p.write_bytes(png_claiming(4, 4)[:-12]), p)[1], "a.png", "truncated"),
}


@pytest.mark.parametrize("case", sorted(IMAGE_CASES))
def test_damaged_pattern_image_is_refused_before_decoding(tmp_path, case, allocates_at_most):
    from relume.io.images import read_image

    damage, name, words = IMAGE_CASES[case]
    p = damage(tmp_path / name)
    with allocates_at_most(64), pytest.raises(InputError, match=f"^image '{p}'") as e:  # no 37 GiB allocation
        read_image(p)
    assert words in str(e.value), str(e.value)


@pytest.mark.parametrize("case", sorted(IMAGE_CASES))
def test_damaged_pattern_cli_prints_one_line_and_no_library_line(pristine_model, tmp_path, capfd, case):
    damage, name, words = IMAGE_CASES[case]
    p = damage(tmp_path / name)
    capfd.readouterr()
    out = tmp_path / "o.exr"
    result = run("render", pristine_model, "--pattern", p, "-o", out)
    assert_one_line_error(result, str(p), words)
    assert result.stdout == "" and not out.exists()
    c_out, c_err = capfd.readouterr()  # what the C libraries wrote to the process's fd 1 and 2
    assert c_out == "" and c_err == "", (c_out, c_err)


def test_a_sound_pattern_of_each_kind_still_reads(tmp_path):
    from relume.io.images import read_image, write_image

    image = np.random.default_rng(1).random((64, 80, 3), dtype=np.float32)
    for name in ("a.png", "a.exr"):
        write_image(tmp_path / name, image)
        assert read_image(tmp_path / name).shape == (64, 80, 3)


# ---- partial truths ------------------------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 99, "x", 1.5, None])
@pytest.mark.parametrize("suffix", [".npz", ".zarr"])
def test_partial_truth_of_another_version_is_refused(tmp_path, suffix, version):
    from relume.io.datasets import PartialTruth, load_partial_truth, save_partial_truth

    rng = np.random.default_rng(0)
    pt = PartialTruth(rng.random((6, 8, 3, 4), dtype=np.float32), np.array([1, 5, 7, 9]),
                      rng.random((2, 3, 4, 5), dtype=np.float32), np.array([3, 20]), (4, 5))
    p = tmp_path / f"t{suffix}"
    save_partial_truth(p, pt)
    load_partial_truth(p)  # the control
    if suffix == ".zarr":
        edit_json(p / "zarr.json", lambda d: d["attributes"].pop("version") if version is None
                  else d["attributes"].__setitem__("version", version))
    else:
        with np.load(p) as z:
            arrays = {k: z[k] for k in z.files if k != "version"}
        np.savez(p, **arrays, **({} if version is None else {"version": np.asarray(version)}))
    with pytest.raises(InputError, match=f"^partial truth '{p}' must have format version 1, got"):
        load_partial_truth(p)
