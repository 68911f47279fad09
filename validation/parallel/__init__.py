"""Parallel execution: generic executors (process pool, Dask) and shadecheck's render and suite jobs."""
