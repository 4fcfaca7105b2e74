"""The fast twins of the agents engine: every agent sampling at an instant, stepped together.

``base`` (the cohort agent and the synchronous joining), ``scalar`` (plain Python, small
networks), ``vector`` (numpy; ``vector2`` for second-order agents), ``schedule`` (a synchronous
run's network worked out ahead) and ``network_vec`` (the network of partial cohorts, in
arrays). Held to :mod:`fwat_des.engine.agent` and :mod:`fwat_des.engine.network` bit for bit
(tests/test_engines.py, tests/test_engines_second.py).

Imports: what :mod:`fwat_des.engine` may, and the agents engine's own modules.
"""
