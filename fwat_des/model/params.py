"""Parameters of a law, a delay model or a loss model: a pydantic model the plug-in declares
(``class Params(fd.LawParams): k: float = 1.0; limit: float = Field(gt=0)``), whose fields
are the plug-in's keys in the scenario file (``[protocol]``, ``[network.delay]``, ...).

The number types every section of the scenario file uses live here too, so that the shipped
laws and models declare their parameters exactly as a user's do.

Imports: nothing of fwat_des.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StrictFloat

#: Every time (instant or duration) in seconds must lie within ±MAX_SECONDS, so that it fits
#: the integer-nanosecond clock (int64 holds ±9.2e9 s) with room for sums like t + delay.
MAX_SECONDS = 1e9

Float = StrictFloat
PosFloat = Annotated[StrictFloat, Field(gt=0)]
NonNegFloat = Annotated[StrictFloat, Field(ge=0)]
#: An instant on the simulation clock, in seconds.
Instant = Annotated[StrictFloat, Field(ge=-MAX_SECONDS, le=MAX_SECONDS)]
#: A duration in seconds, ≥ 0 (or > 0 for PosDuration).
Duration = Annotated[StrictFloat, Field(ge=0, le=MAX_SECONDS)]
PosDuration = Annotated[StrictFloat, Field(gt=0, le=MAX_SECONDS)]
Probability = Annotated[StrictFloat, Field(ge=0, le=1)]


class Params(BaseModel):
    """Base of a plug-in's parameters: frozen, unknown keys refused, no inf or nan.

    Each field is one key of the scenario file; a field without a default is required. A
    validation error names the key (``protocol.limit: must be > 0``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class LawParams(Params):
    """The parameters of a law: its keys in ``[protocol]`` (``law`` and ``guard`` are taken)."""


class NoParams(LawParams):
    """A law without parameters."""
