from pathlib import Path

import pytest

DEV_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "dev.npz"


@pytest.fixture(scope="session")
def dev_dataset():
    """The shared rendered development dataset (36x48 px, 16x16 lights)."""
    if not DEV_DATA.exists():
        pytest.skip(f"development data not found at {DEV_DATA}")
    from relume.store import load_dataset

    return load_dataset(DEV_DATA)


@pytest.fixture(scope="session")
def make_stored_model(tmp_path_factory):
    """``make_stored_model(seed)`` -> ``(model, path)``: a small kernel Nyström model (γ = 0.25,
    20 samples of a 12x16 px, 8x10-light synthetic transport) and its Zarr store."""
    from relume.linalg import Truncation
    from relume.modelstore import save_model
    from relume.nystrom import fit
    from relume.rigs import MatrixRig
    from relume.sampling import uniform_random_samples
    from relume.synthetic import synthetic_transport

    def make(seed: int):
        T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 10), rank=6, shadows=1, seed=seed)
        model = fit(uniform_random_samples(MatrixRig(T), 20, seed=seed - 2), gamma=0.25, truncation=Truncation("relative", 1e-6))
        path = tmp_path_factory.mktemp(f"stored{seed}") / "m.zarr"
        save_model(path, model)
        return model, path

    return make
