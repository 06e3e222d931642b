"""The closed set of outcomes the wearer can be told about, and how a decision maps to one.

An outcome is a short dotted name (``accepted.walk``, ``refused.already_standing``,
``safety.estop``). It is what travels on the feedback socket and what the prompt list
(``config/prompts.toml``) gives a phrase for, so both sides and the config are checked against
this one list: a prompt for an outcome that cannot happen, or an outcome without a prompt, is
refused by ``exovoice check-config``.
"""

from __future__ import annotations

from typing import Final

from appliance.motion.fsm import FSM_REFUSAL_CODES, INTENTS

#: Refusals decided outside the state machine: the speed range (controller), the latched
#: e-stop, a walk without a voice heartbeat, the H3 refusing position control (motion process).
OTHER_REFUSAL_CODES: Final = frozenset({"speed_limit", "estop", "no_voice", "exo_refused"})
REFUSAL_CODES: Final = FSM_REFUSAL_CODES | OTHER_REFUSAL_CODES

#: Heard by the voice process itself.
WAKE: Final = "wake"  # the wake word: an earcon, not words
NOT_UNDERSTOOD: Final = "not_understood"  # the wake word, then nothing that is a command
MOTION_LINK_LOST: Final = "safety.motion_link_lost"  # heartbeats not delivered

#: Safety events the motion process announces (its run-log event kind -> outcome).
SAFETY_OUTCOMES: Final = {
    "estop": "safety.estop",
    "feedback_lost": "safety.feedback_lost",
    "voice_lost": "safety.voice_lost",
    "fault": "safety.fault",
}

OUTCOMES: Final = frozenset(
    {WAKE, NOT_UNDERSTOOD, MOTION_LINK_LOST, "reset.accepted", "reset.refused"}
    | {f"accepted.{intent}" for intent in INTENTS}
    | {f"refused.{code}" for code in REFUSAL_CODES}
    | set(SAFETY_OUTCOMES.values())
)
#: Outcomes that a newer, ordinary one never cuts short (``player``).
URGENT: Final = frozenset(set(SAFETY_OUTCOMES.values()) | {MOTION_LINK_LOST})


def intent_outcome(intent: str, accepted: bool, code: str) -> str:
    """The outcome of one intent decision; an unlisted refusal code is told as "refused"
    generically rather than not at all (``refused.unknown_intent`` says "say again")."""
    if accepted:
        return f"accepted.{intent}"  # only the motion core's intents are ever accepted
    return f"refused.{code}" if code in REFUSAL_CODES else "refused.unknown_intent"


def reset_outcome(accepted: bool) -> str:
    return "reset.accepted" if accepted else "reset.refused"
