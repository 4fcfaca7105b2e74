"""What comes out of a run: ``Result`` and its metrics (plain data), figures, reports, run
directories.

``results`` (``Result``), ``metrics`` (disagreement, settling time, the metrics of a run),
``plotting`` and the figure modules (matplotlib, imported inside functions only), ``report``
(the text the command line prints), ``rundir`` (the files ``fwat-des run`` writes,
atomically), ``manifest``, ``leftovers`` and ``interrupts`` (output directories that survive
signals and kills).

Imports: :mod:`fwat_des.model`, :mod:`fwat_des.scenario`, :mod:`fwat_des.reference` (the
continuous-time overlay). Never the engine: a ``Result`` is plain data.
"""
