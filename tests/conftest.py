"""Shared fixtures: a rendered scene dataset that the repository makes itself, and a stored model.

The rendered dataset
--------------------
Tests that need *rendered* data (Monte Carlo noise, shadows, interreflection: what synthetic
low-rank matrices lack) use :data:`SCENE_JOB`, rendered with relume's own virtual rig
(:func:`relume.scenes.ground_truth.render_ground_truth`) on first use and cached:

- the scene is ``interreflection``: an open box with red and green walls and white diffuse objects,
  diffuse light bouncing between coloured walls (the character of the development scene these tests
  were written on: diffuse objects between two coloured walls, 36x48 px, 16x16 lights, frozen noise);
- 48x36 px and 16x16 lights, so every test can sample up to 150 pixels and 150 lights (S = 150 is the
  largest capture they fit) out of 1728 pixels and 256 lights;
- 128 spp with one seed for every column (frozen noise, as the development data's): the spp at which
  an image's Monte Carlo noise matches the development data's 3.6 % at its central light (measured on
  16 lights against 2048-spp renders: 3.8-4.4 % for lights away from the walls, 6 % at 64 spp, 3 % at
  256; lights by the walls' tops, lit at grazing angles, tens of per cent);
- cached under pytest's cache folder (``.pytest_cache/d/relume-test-data``; ``pytest --cache-clear``
  renders it again), or ``$XDG_CACHE_HOME/relume/test-data`` when the cache plugin is off, in a file
  named by a hash of the job, the source of :mod:`relume.scenes` and the Mitsuba version and variant,
  so a change to any of them renders a new one. A lock serialises concurrent sessions.

Refusals that must come before anything is allocated (a claimed size of terabytes, a sweep of 10^9
entries) are checked by the fixture ``allocates_at_most``: the peak of Python's traced memory (numpy's arrays
included), not the clock, so a busy machine cannot fail them.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import tracemalloc
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a longer form of a test that also runs in a cheap form; "
                                       "collected only with RELUME_SLOW=1 (deselected, not skipped, otherwise)")


def pytest_collection_modifyitems(config, items):
    """Deselect ``@pytest.mark.slow`` tests unless ``RELUME_SLOW`` is set, so ``make test`` skips nothing."""
    if os.environ.get("RELUME_SLOW"):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]


#: Parameters of the rendered test dataset (see the module notes for why these).
SCENE_JOB = dict(scene="interreflection", size=(48, 36), lights=(16, 16), spp=128, seed=0)


def scene_data_key(job) -> str:
    """A short hash of everything that determines ``job``'s render: its key (scene version
    included), every module of :mod:`relume.scenes` (renderer, light plane), Mitsuba's version and
    the variant this process would render with."""
    import relume.scenes as scenes
    from relume.scenes._mitsuba import choose_variant

    h = hashlib.sha256(json.dumps(job.key(), sort_keys=True).encode())
    for path in sorted(Path(scenes.__file__).parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    h.update(metadata.version("mitsuba").encode() + b"\0" + choose_variant().encode())
    return h.hexdigest()[:16]


def _cache_dir(config) -> Path:
    cache = getattr(config, "cache", None)
    if cache is not None:
        return Path(cache.mkdir("relume-test-data"))
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = base / "relume" / "test-data"
    path.mkdir(parents=True, exist_ok=True)
    return path


def rendered_dataset_path(config, params: dict = SCENE_JOB) -> Path:
    """The cached render of ``params`` (a :class:`~relume.scenes.ground_truth.RenderJob`'s fields),
    rendered first if absent or unreadable."""
    pytest.importorskip("mitsuba", reason="the rendered test dataset needs the render extra (make env installs it)")
    from relume.scenes.ground_truth import RenderJob, render_ground_truth
    from relume.io.datasets import load_dataset

    job = RenderJob(**params)
    folder = _cache_dir(config)
    path = folder / f"{job.scene}-{scene_data_key(job)}.npz"
    with open(folder / f"{path.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another session rendering the same file: wait for it
        if path.exists():
            try:
                load_dataset(path)
                return path
            except Exception:  # noqa: BLE001 - our own cache file, damaged in any way: render it again
                path.unlink()
        render_ground_truth(path, job, batch_rows=4)
    return path


@pytest.fixture(scope="module")
def smooth_T():
    """A smooth transport of rank about 4 over a 12x12 light plane: (12, 16, 3, 12, 12), float32
    (the noise-estimate tests' rig: ``NoisyRig(smooth_T, ...)``)."""
    H, W, C, L = 12, 16, 3, 12
    rng = np.random.default_rng(3)
    u = np.linspace(0, 1, L)
    basis = [np.outer(np.cos(np.pi * a * u), np.cos(np.pi * b * u)).ravel() + 1.2 for a, b in ((0, 0), (1, 0), (0, 1), (1, 1))]
    A = rng.random((H * W * C, 4))
    return (A @ np.array(basis)).astype(np.float32).reshape(H, W, C, L, L)


@pytest.fixture(scope="session")
def scene_dataset_path(pytestconfig) -> Path:
    """The rendered test dataset's ``.npz`` (:data:`SCENE_JOB`), rendered on first use and cached."""
    return rendered_dataset_path(pytestconfig)


@pytest.fixture(scope="session")
def scene_dataset(scene_dataset_path):
    """The rendered test dataset (:data:`SCENE_JOB`) loaded: ``T`` of shape (36, 48, 3, 16, 16)."""
    from relume.io.datasets import load_dataset

    return load_dataset(scene_dataset_path)


@pytest.fixture(scope="session")
def make_stored_model(tmp_path_factory):
    """``make_stored_model(seed)`` -> ``(model, path)``: a small kernel Nyström model (γ = 0.25,
    20 samples of a 12x16 px, 8x10-light synthetic transport) and its Zarr store."""
    from relume.core.linalg import Truncation
    from relume.io.models import save_model
    from relume.core.method import fit
    from relume.capture.rigs import MatrixRig
    from relume.capture.sampling import uniform_random_samples
    from relume.evaluation.synthetic import synthetic_transport

    def make(seed: int):
        T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 10), rank=6, shadows=1, seed=seed)
        model = fit(uniform_random_samples(MatrixRig(T), 20, seed=seed - 2), gamma=0.25, truncation=Truncation("relative", 1e-6))
        path = tmp_path_factory.mktemp(f"stored{seed}") / "m.zarr"
        save_model(path, model)
        return model, path

    return make


def pytest_sessionfinish(session, exitstatus):
    """With ``RELUME_NO_SKIPS=1`` (CI: ``.ci/run``), a skipped test fails the run, naming why it skipped.

    A test skips only where the machine lacks what it needs (Mitsuba, Chromium, Dask); in CI that is
    a broken set-up, not a pass.
    """
    if not os.environ.get("RELUME_NO_SKIPS"):
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter is not None else []
    if skipped:
        for report in skipped:
            reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
            reporter.write_line(f"RELUME_NO_SKIPS: skipped {report.nodeid}: {reason}", red=True)
        reporter.write_line(f"RELUME_NO_SKIPS: {len(skipped)} skipped tests fail this run", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@contextlib.contextmanager
def _allocates_at_most(mib: float):
    """Assert that the block's peak traced allocation (Python objects and numpy arrays) stays under
    ``mib`` MiB: a refusal before allocating, checked by memory instead of time."""
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    try:
        yield
    finally:
        peak = tracemalloc.get_traced_memory()[1] - base
        if not was_tracing:
            tracemalloc.stop()
    assert peak < mib * 2**20, f"allocated {peak / 2**20:.1f} MiB at its peak, want < {mib} MiB"


@pytest.fixture
def allocates_at_most():
    """The context manager :func:`_allocates_at_most` (``with allocates_at_most(64): ...``)."""
    return _allocates_at_most
