"""Parameter sweeps: grid expansion, the batch/process/Dask engines, scoring, the sweep's files."""
