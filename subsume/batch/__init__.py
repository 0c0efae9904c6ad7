"""Batches of simulated episodes: seeds x sweeps x arenas, on a process pool or Dask.

The command is ``subsume batch`` (:mod:`subsume.batch.commands`); the pieces are usable on
their own:

- :mod:`subsume.schema.overrides`: ``--set``/``--sweep`` parsing and applying to a robot file;
- :mod:`subsume.batch.episodes`: the picklable episode function run by the workers;
- :mod:`subsume.batch.executors`: the local process pool and the Dask executor;
- :mod:`subsume.batch.summary`: result files (CSV, Parquet) and per-combination statistics.

Nothing here imports the simulator, Dask or pyarrow until it is used.
"""

from __future__ import annotations

__all__: list[str] = []
