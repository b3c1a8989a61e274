"""Relighting a model: light descriptions, blockwise products, out of core, Dask, jobs."""
