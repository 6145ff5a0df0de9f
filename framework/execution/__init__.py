"""Where an analysis' work runs, and how it survives a stop: executors (this process, local
worker processes, a Dask cluster), sampling in seeded chunks, and checkpoints of those chunks."""
