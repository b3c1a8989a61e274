"""Relighting: applying a model to lighting (relight = applying a model; render = running the renderer).

Owns: light descriptions (point lights, light lists, patterns, sequences) and the light vectors
they make (``lights``), the blockwise products ``T · L`` that give images (``products``), streaming
from a model store (``outofcore``), Dask (``distributed``), and the jobs behind ``relume render``,
``relume compare`` and ``relume reconstruct`` (``jobs``). The names below are its API; inside, the
imports run ``lights <- products <- outofcore <- distributed <- jobs``.

May import: :mod:`relume.core`, :mod:`relume.io`, the base modules, and Zarr, Dask and matplotlib
(lazily). Not scenes, capture, evaluation or the CLI.
"""

from .lights import (Animation, as_light_batch, bilinear_light_weights, grid_light_positions, index_lights_vector,
                     IndexLight, interpolate_keyframes, lights_to_vector, load_sequence, MAX_KEYFRAME_LIGHTS,
                     MAX_LIGHT_POWER, MAX_SEQUENCE_FPS, MAX_SEQUENCE_FRAMES, parse_index_light, parse_point_light,
                     pattern_vector, point_lights_vector, PointLight, resample_matrix, resample_pattern)
from .products import (block_bounds, BLOCK_BYTES, block_product, block_rows_for, check_exposure, clipped_line,
                       flat_to_images, light_support, light_tile_size, light_tiles, MAX_EXPOSURE_STOPS,
                       MAX_UNTILED_LIGHTS, reconstruction_block_rows, relight_images, relight_pattern,
                       relight_points, relight_rows, TILED_BLOCK_ROWS, transport_product)


__all__ = [
    "Animation", "as_light_batch", "bilinear_light_weights", "block_bounds", "BLOCK_BYTES", "block_product",
    "block_rows_for", "check_exposure", "clipped_line", "flat_to_images", "grid_light_positions",
    "index_lights_vector", "IndexLight", "interpolate_keyframes", "light_support", "light_tile_size",
    "light_tiles", "lights_to_vector", "load_sequence", "MAX_EXPOSURE_STOPS", "MAX_KEYFRAME_LIGHTS",
    "MAX_LIGHT_POWER", "MAX_SEQUENCE_FPS", "MAX_SEQUENCE_FRAMES", "MAX_UNTILED_LIGHTS", "parse_index_light",
    "parse_point_light", "pattern_vector", "point_lights_vector", "PointLight", "reconstruction_block_rows",
    "relight_images", "relight_pattern", "relight_points", "relight_rows", "resample_matrix",
    "resample_pattern", "TILED_BLOCK_ROWS", "transport_product",
]
