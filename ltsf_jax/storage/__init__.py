"""Floor 5, stored sweeps: the resumable zarr store, its chunked spec, and the executors
that fill it (this process or a Ray cluster)."""
