"""Studies and sweeps: a base scenario, a grid of axes and repeats, run through an executor.

``study`` (study files and planning: axes, runs, seeds), ``sweep`` (``fd.sweep`` and
``run_study``), ``executor`` (pools, faults, retries), ``store`` (the sweep directory:
``runs.parquet`` and its journal), ``measures`` (extra per-run columns), ``figures`` (heatmaps,
lines and the summary), ``progress``.

Imports: everything below the command line: :mod:`fwat_des.model`, ``scenario``,
``reference``, ``output``, ``engine``.
"""
