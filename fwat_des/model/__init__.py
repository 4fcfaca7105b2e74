"""The model: the mathematics a run is made of, written against plain values.

``clock`` (integer nanoseconds), ``streams`` (random streams keyed by what they are for),
``graphs`` (named graphs and the topology schedule) and ``spectra`` (λ2, λmax), ``laws``
(per-agent control laws), ``links`` (delay and loss models of a directed link),
``dynamics`` (exact closed forms between samples) and ``engines`` (which engine can run
what).

Imports: nothing of fwat_des — the bottom of the package. Everything else builds on it: the
scenario schema reads its registries of laws and link models.
"""
