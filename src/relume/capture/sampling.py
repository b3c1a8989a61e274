"""Choosing and taking samples from a rig.

This module holds the uniform random choice of section 5.1 (the validation's simulated capture)
and the gathering of a rig's rows and columns into :class:`~relume.core.nystrom.Samples`.
"""

from __future__ import annotations

import numpy as np

from ..errors import require
from ..core.nystrom import Samples
from .rigs.base import column_noise_of


def take_samples(rig, pixels, lights, *, symmetric: bool = False) -> Samples:
    """Measure the given pixels (rows) and lights (columns) on a rig.

    Parameters
    ----------
    rig : Rig
    pixels : array of int, shape (r,)
        Flat pixel indices ``y·W + x`` (ignored for symmetric rigs: the lit points are ``lights``).
    lights : array of int, shape (c,)

    Returns
    -------
    Samples
    """
    H, W, C = rig.image_shape
    lights = np.asarray(lights, dtype=np.int64)
    cols = rig.columns(lights)  # (c, H, W, C)
    columns = np.ascontiguousarray(cols.reshape(len(lights), H * W * C).T, dtype=np.float32)
    if symmetric:
        return Samples(columns, None, lights.copy(), lights, (H, W, C), tuple(rig.light_shape), True)
    pixels = np.asarray(pixels, dtype=np.int64)
    rows = np.asarray(rig.rows(pixels), dtype=np.float32).reshape(len(pixels) * C, -1)
    return Samples(columns, np.ascontiguousarray(rows), pixels, lights, (H, W, C), tuple(rig.light_shape), False,
                   column_noise=column_noise_of(rig, lights))


def random_indices(count: int, size: int, rng: np.random.Generator, name: str) -> np.ndarray:
    """``count`` distinct indices of ``range(size)``, uniformly at random, sorted."""
    require(1 <= count <= size, f"{name} must be >= 1 and <= {size}, got {count}")
    return np.sort(rng.choice(size, size=count, replace=False))


def uniform_random_samples(rig, samples: int, *, seed: int = 0, symmetric: bool = False) -> Samples:
    """Section 5.1's simulated capture: S pixels and S lights uniformly at random.

    Parameters
    ----------
    rig : Rig
    samples : int
        ``S``: pixels and lights each (lights only when symmetric).
    seed : int, keyword-only

    Raises
    ------
    InputError
        If S is not in ``[1, min(H·W, n) - 1]`` (at least one light must stay unsampled).
    """
    H, W, _ = rig.image_shape
    n = int(np.prod(rig.light_shape))
    limit = min(H * W, n) - 1
    require(1 <= samples <= limit, f"samples must be >= 1 and < min(pixels={H * W}, lights={n}) = {limit + 1}, got {samples}")
    rng = np.random.default_rng(seed)
    lights = random_indices(samples, n, rng, "samples")
    pixels = lights.copy() if symmetric else random_indices(samples, H * W, rng, "samples")
    return take_samples(rig, pixels, lights, symmetric=symmetric)


# ---- light selection: uniform on the plane, batch after batch (section 4, "Column Sampling") ------

#: Points of the low-discrepancy sequence drawn per light cell before giving up on hitting the
#: remaining free cells by the sequence alone (then the farthest free cells fill the batch). For a
#: power-of-two grid the first ``n`` Sobol points hit every cell once, so this is never reached;
#: for other grids the sequence still hits all but a few cells within a few ``n`` points.
SEQUENCE_POINTS_PER_CELL = 8


def sobol_points(count: int, *, seed: int) -> np.ndarray:
    """The first ``count`` points of a scrambled 2-D Sobol sequence in ``[0, 1)²``.

    Drawn as a whole power of two (``random_base2``), so the first ``count`` points are the same
    for every ``count``: a later, longer draw extends an earlier one.

    Returns
    -------
    ndarray of shape (count, 2), float64, columns (u, v) = (x, y) on the plane
    """
    from scipy.stats import qmc

    if count <= 0:
        return np.zeros((0, 2))
    m = max(0, int(np.ceil(np.log2(count))))
    return qmc.Sobol(d=2, scramble=True, seed=seed).random_base2(m)[:count]


def grid_cells(points: np.ndarray, grid_shape: tuple[int, int]) -> np.ndarray:
    """Flat cell index ``ly·Lx + lx`` of points ``(u, v)`` in ``[0, 1)²`` on an ``(Ly, Lx)`` grid.

    Returns
    -------
    ndarray of shape (k,), int64
    """
    Ly, Lx = grid_shape
    lx = np.minimum((points[:, 0] * Lx).astype(np.int64), Lx - 1)
    ly = np.minimum((points[:, 1] * Ly).astype(np.int64), Ly - 1)
    return ly * Lx + lx


def grid_positions(grid_shape: tuple[int, int]) -> np.ndarray:
    """Centres of an ``(Ly, Lx)`` grid's cells in ``[0, 1]²``, one row per flat index.

    Returns
    -------
    ndarray of shape (Ly·Lx, 2), float64, columns (x, y)
    """
    Ly, Lx = grid_shape
    ly, lx = np.divmod(np.arange(Ly * Lx), Lx)
    return np.stack([(lx + 0.5) / Lx, (ly + 0.5) / Ly], axis=1)


def farthest_point_indices(positions: np.ndarray, count: int, *, taken=(), seed: int = 0) -> np.ndarray:
    """Greedy farthest-point sampling: each new index is the free one farthest from all chosen.

    Parameters
    ----------
    positions : ndarray of shape (L, d)
        Light positions on a plane, or unit directions.
    count : int
        New indices wanted.
    taken : array of int, shape (t,)
        Already sampled; never returned, and new points keep away from them.
    seed : int, keyword-only
        Picks the first point when nothing is taken yet; ties go to the lowest index.

    Returns
    -------
    ndarray of shape (count,), int64, in the order chosen
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(len(positions), -1)
    L = len(positions)
    taken = np.asarray(taken, dtype=np.int64)
    free = L - np.unique(taken).size
    require(0 <= count <= free, f"lights wanted must be >= 0 and <= the {free} not yet sampled, got {count}")
    chosen = []
    distance = np.full(L, np.inf)
    for j in taken:
        distance = np.minimum(distance, np.linalg.norm(positions - positions[j], axis=1))
    distance[taken] = -1.0
    for _ in range(count):
        if taken.size == 0 and not chosen:
            j = int(np.random.default_rng(seed).integers(L))
        else:
            j = int(np.argmax(distance))
        chosen.append(j)
        distance = np.minimum(distance, np.linalg.norm(positions - positions[j], axis=1))
        distance[j] = -1.0
    return np.asarray(chosen, dtype=np.int64)


def next_lights(light_shape: tuple[int, ...], count: int, *, taken=(), seed: int = 0,
                light_positions: np.ndarray | None = None) -> np.ndarray:
    """The next batch of lights, uniformly distributed on the light plane, none already taken.

    For a grid ``(Ly, Lx)``: the scrambled Sobol sequence (seeded) is walked from its start and each
    point mapped to its grid cell; cells already taken are skipped. Since every batch continues the
    same sequence, the union of all batches is itself a prefix of one low-discrepancy sequence,
    so it stays uniform however many batches are taken. For a list of lights ``(L,)``: farthest-point
    sampling on ``light_positions`` (or on the index line when positions are not given).

    Parameters
    ----------
    light_shape : (Ly, Lx) or (L,)
    count : int
        Lights wanted, ``0 <= count <= n - len(taken)``.
    taken : array of int, shape (t,), keyword-only
        Flat indices of lights already sampled.
    seed : int, keyword-only
        Scrambling of the sequence (or the first point of farthest-point sampling).
    light_positions : ndarray of shape light_shape + (d,), optional
        Used for light lists.

    Returns
    -------
    ndarray of shape (count,), int64
        Flat light indices, distinct and not in ``taken``, in the order the sequence visits them.

    References
    ----------
    Wang et al. 2009, section 4: "r point light sources uniformly distributed on the diffuser plane".
    """
    light_shape = tuple(int(s) for s in light_shape)
    n = int(np.prod(light_shape))
    taken = np.unique(np.asarray(taken, dtype=np.int64))
    require(taken.size == 0 or (taken.min() >= 0 and taken.max() < n), f"taken lights must be in [0, {n})")
    free = n - taken.size
    require(0 <= count <= free, f"lights wanted must be >= 0 and <= the {free} not yet sampled, got {count}")
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    if len(light_shape) != 2:
        positions = (np.arange(n, dtype=np.float64)[:, None] if light_positions is None
                     else np.asarray(light_positions, dtype=np.float64).reshape(n, -1))
        return farthest_point_indices(positions, count, taken=taken, seed=seed)
    wanted = taken.size + count
    used = np.zeros(n, dtype=bool)
    used[taken] = True
    order: list[int] = []
    drawn = 0
    limit = SEQUENCE_POINTS_PER_CELL * n
    while len(order) < count and drawn < limit:
        # Extend the draw (a longer draw starts with the shorter one), then walk the new part.
        size = min(limit, max(2 * drawn, 2 * wanted, 16))
        cells = grid_cells(sobol_points(size, seed=seed), light_shape)[drawn:]
        drawn = size
        for j in cells:
            if not used[j]:
                used[j] = True
                order.append(int(j))
                if len(order) == count:
                    break
    if len(order) < count:  # the sequence missed the last free cells: fill by farthest point
        rest = farthest_point_indices(grid_positions(light_shape), count - len(order),
                                      taken=np.flatnonzero(used), seed=seed)
        order.extend(int(j) for j in rest)
    return np.asarray(order, dtype=np.int64)


# ---- pixel selection: k-means on the sampled columns (section 4, "Row Sampling") ---------------

#: Above this many pixels k-means runs as MiniBatchKMeans fitted on a random subset of this many
#: pixels (then every pixel is assigned to its nearest centre). Full k-means on a million pixels
#: takes minutes; mini-batches on 65536 give the same clusters to within k-means' own variance
#: (ECOSYSTEM.md: 300k x 150 into 150 clusters, ~2 s mini-batch vs ~19 s full).
KMEANS_FULL_LIMIT = 65536

#: Dimensions kept (principal directions of the pixel features) before mini-batch k-means on many
#: pixels: 1e6 pixels x 450 features (150 lights x 3 channels) would cost ~1e11 flops per
#: assignment pass; 32 principal directions hold nearly all the variance of light transport
#: features (they are themselves of low rank, which is the premise of the method).
KMEANS_LARGE_DIMS = 32

#: Pixels whose covariance gives those principal directions (8192 x 450 features: ~0.1 s).
KMEANS_PCA_SUBSET = 8192


def pixel_features(columns: np.ndarray, n_channels: int) -> np.ndarray:
    """Each pixel's values under the sampled lights, all channels packed into one vector.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
        Sampled columns (row ``p·C + ch``).
    n_channels : int

    Returns
    -------
    ndarray of shape (m / C, C·c), float32 (a view when ``columns`` is C-contiguous float32)
    """
    m, c = columns.shape
    return np.asarray(columns, dtype=np.float32).reshape(m // n_channels, n_channels * c)


def kmeans_pixels(features: np.ndarray, count: int, *, taken=(), seed: int = 0) -> np.ndarray:
    """Stratified pixel choice: k-means on the pixels' sampled values, one pixel per new cluster.

    All pixels are clustered into ``len(taken) + count`` clusters, so that clusters already
    holding a sampled pixel are covered; each of the ``count`` largest uncovered clusters gives the
    free pixel nearest its centre (if fewer are uncovered, the largest clusters give a second
    pixel, and so on). The union of batches thus stays spread over the clusters of the current
    columns, as the paper's stratified row sampling wants.

    Parameters
    ----------
    features : ndarray of shape (P, d)
        Per-pixel vectors (:func:`pixel_features`), ``P = H·W``.
    count : int
        Pixels wanted, ``0 <= count <= P - len(taken)``.
    taken : array of int, shape (t,), keyword-only
        Pixels already sampled: never returned.
    seed : int, keyword-only
        Seeds k-means (and the subset for MiniBatchKMeans).

    Returns
    -------
    ndarray of shape (count,), int64
        Distinct flat pixel indices ``y·W + x`` not in ``taken``.

    References
    ----------
    Wang et al. 2009, section 4: "We then employ k-means to cluster the {r̂_i} into r clusters. For
    each cluster, the vector closest to the cluster center vector is selected as the sampling pixel."
    """
    features = np.asarray(features, dtype=np.float32)
    P = features.shape[0]
    taken = np.unique(np.asarray(taken, dtype=np.int64))
    require(taken.size == 0 or (taken.min() >= 0 and taken.max() < P), f"taken pixels must be in [0, {P})")
    free_mask = np.ones(P, dtype=bool)
    free_mask[taken] = False
    free = int(free_mask.sum())
    require(0 <= count <= free, f"pixels wanted must be >= 0 and <= the {free} not yet sampled, got {count}")
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    k = min(P, taken.size + count)
    if P <= KMEANS_FULL_LIMIT:
        labels, centres = _cluster(features, k, seed=seed)
    else:
        labels, centres, features = _cluster_large(features, k, seed=seed)
    distance = _squared_distance_to_centre(features, centres, labels)
    sizes = np.bincount(labels, minlength=k)
    covered = np.zeros(k, dtype=bool)
    covered[labels[taken]] = True
    # Per cluster, its free pixels ordered by distance to the centre.
    order = np.lexsort((distance, labels))
    order = order[free_mask[order]]
    starts = np.searchsorted(labels[order], np.arange(k + 1))
    # Clusters in the order they give pixels: uncovered first, larger first, then the rest.
    rank = np.lexsort((np.arange(k), -sizes, covered))
    chosen: list[int] = []
    depth = np.zeros(k, dtype=np.int64)  # free pixels already given by each cluster
    while len(chosen) < count:
        progressed = False
        for j in rank:
            if len(chosen) == count:
                break
            a, b = starts[j], starts[j + 1]
            if a + depth[j] < b:
                chosen.append(int(order[a + depth[j]]))
                depth[j] += 1
                progressed = True
        if not progressed:  # pragma: no cover - every free pixel is in some cluster
            break
    return np.asarray(chosen, dtype=np.int64)


def _cluster(features: np.ndarray, k: int, *, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Full k-means (one init, seeded): labels ``(P,)`` int64 and centres ``(k, d)`` float32."""
    import warnings

    from sklearn.cluster import KMeans
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings():
        # Fewer distinct pixels than clusters (black background) leaves clusters empty; the
        # caller's filling loop handles that, so the warning says nothing useful here.
        warnings.simplefilter("ignore", ConvergenceWarning)
        km = KMeans(n_clusters=k, n_init=1, random_state=seed).fit(features)
    return km.labels_.astype(np.int64), km.cluster_centers_.astype(np.float32)


def _cluster_large(features: np.ndarray, k: int, *, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mini-batch k-means for many pixels: ``(labels (P,), centres (k, d'), projected (P, d'))``.

    Features wider than :data:`KMEANS_LARGE_DIMS` are first projected on their principal
    directions (from a subset's covariance); MiniBatchKMeans is fitted on a random subset of
    :data:`KMEANS_FULL_LIMIT` pixels, then every pixel is assigned to its nearest centre. Centres
    and distances live in the projected space, which is returned with them.
    """
    from sklearn.cluster import MiniBatchKMeans

    P, d = features.shape
    rng = np.random.default_rng(seed)
    subset = np.sort(rng.choice(P, size=KMEANS_FULL_LIMIT, replace=False))
    projected = features
    if d > KMEANS_LARGE_DIMS:
        sample = features[subset[:: max(1, subset.size // KMEANS_PCA_SUBSET)]].astype(np.float64)
        mean = sample.mean(axis=0)
        centred = sample - mean
        # Principal directions from the (d, d) covariance: far cheaper than an SVD of the subset.
        _, vectors = np.linalg.eigh(centred.T @ centred)
        basis = np.ascontiguousarray(vectors[:, ::-1][:, :KMEANS_LARGE_DIMS], dtype=np.float32)  # (d, d')
        projected = np.empty((P, KMEANS_LARGE_DIMS), dtype=np.float32)
        for a in range(0, P, _ASSIGN_BLOCK):
            np.matmul(features[a : a + _ASSIGN_BLOCK], basis, out=projected[a : a + _ASSIGN_BLOCK])
        projected -= (mean @ basis).astype(np.float32)
    km = MiniBatchKMeans(n_clusters=k, n_init=1, random_state=seed, batch_size=4096).fit(projected[subset])
    centres = km.cluster_centers_.astype(np.float32)
    return _nearest_centre(projected, centres), centres, projected


#: Pixels per block when assigning pixels to centres (block x k distances stay small).
_ASSIGN_BLOCK = 65536


def _nearest_centre(features: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Label of the nearest centre for each pixel, ``(P,)`` int64, in blocks."""
    c2 = np.einsum("kd,kd->k", centres, centres)
    labels = np.empty(features.shape[0], dtype=np.int64)
    for a in range(0, features.shape[0], _ASSIGN_BLOCK):
        x = features[a : a + _ASSIGN_BLOCK]
        labels[a : a + len(x)] = np.argmin(c2[None, :] - 2.0 * (x @ centres.T), axis=1)
    return labels


def _squared_distance_to_centre(features: np.ndarray, centres: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """``|x_p - centre(label_p)|²`` for every pixel, ``(P,)`` float64, in blocks."""
    out = np.empty(features.shape[0], dtype=np.float64)
    for a in range(0, features.shape[0], _ASSIGN_BLOCK):
        d = features[a : a + _ASSIGN_BLOCK] - centres[labels[a : a + _ASSIGN_BLOCK]]
        out[a : a + len(d)] = np.einsum("pd,pd->p", d, d)
    return out
