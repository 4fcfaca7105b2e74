"""Testing protocols and scenarios with pytest: assertion helpers and the pytest plugin.

Each helper takes a :class:`fwat_des.Result` (what :func:`fwat_des.simulate` returns) and
raises :class:`AssertionError` with a message naming what failed, where and by how much
(``asserts``); :func:`check_law` checks a user's law against the contract every shipped
law meets (``conformance``), :func:`check_delay_model` and :func:`check_loss_model` a delay
or loss model (``network_conformance``). The pytest plugin (``pytest_plugin``, registered
through the ``pytest11`` entry point when the package is installed) adds the fixtures
``fwat_scenario``, ``fwat_graphs`` and ``fwat_rng``.

>>> import fwat_des as fd
>>> from fwat_des.testing import assert_consensus_by
>>> res = fd.simulate(fd.load_scenario("scenarios/paper_example1.toml"))  # doctest: +SKIP
>>> assert_consensus_by(res, t=4.0, tol=1e-6)                             # doctest: +SKIP

Imports: everything below the command line (the references, for the lock-step oracle).
"""

from .asserts import (
    assert_average_preserved,
    assert_consensus_by,
    assert_matches_reference,
    assert_messages_conserved,
)
from .conformance import check_law
from .network_conformance import check_delay_model, check_loss_model

__all__ = [
    "assert_average_preserved",
    "assert_consensus_by",
    "assert_matches_reference",
    "assert_messages_conserved",
    "check_delay_model",
    "check_law",
    "check_loss_model",
]
