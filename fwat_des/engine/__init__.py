"""The discrete-event engine: :func:`simulate` and the three engines that live the samples.

``simulation`` (wiring, event priorities, ``simulate``); the agents engine — ``agent`` (the
life of one sample) and ``network`` (the life of one message) — the readable reference;
and ``cohorts``, its two fast twins, held to it bit for bit.

Imports: :mod:`fwat_des.model`, :mod:`fwat_des.scenario`, :mod:`fwat_des.output` (to build
the ``Result``).
"""
