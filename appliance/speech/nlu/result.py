"""The result of parsing one utterance: what every NLU engine returns."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NluResult:
    """Decision of an NLU engine for one text.

    ``intent`` is one of the intent names of the dataset, or ``None``: no command (the None
    class won, or the best intent's probability was below the threshold). ``probability`` is
    the engine's probability for that decision: for a command, the probability of the intent
    (1.0 for an exact lookup match); for ``None``, the None class's probability or, when a
    command was refused by the threshold, one minus that command's probability.
    ``engine`` names the engine that decided ("builtin" or "snips").
    """

    intent: str | None
    probability: float
    engine: str
