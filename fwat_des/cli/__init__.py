"""The command line ``fwat-des run | check | sweep | plot``.

``verbs`` (the parser, ``main()``, exit codes, ``run``, ``check``, ``plot``), ``sweep`` (the
``sweep`` verb), ``outdir`` (what ``--out`` may be and what ``--overwrite`` may replace).

Imports: anything. Only the standard library at module level, so ``fwat-des --help`` is fast;
the verbs import what they need.
"""

from .verbs import main

__all__ = ["main"]
