"""The motion state machine of the paper's FSM figure, on the ``transitions`` library.

States: sit, standing_up, stand, sitting_down, initiation (locomotion initiation), walk,
completion (locomotion completion) and held (protective hold after a fault). The paper's
rules: walk only from stand; stop from walk goes through completion to stand; speed up / slow
down only while walking; while walking the exoskeleton does not sit, stand or restart the
walking trajectory. Motions end on ``motion_done``, which the controller fires only when the
*measured* joints have reached the target posture (closed loop), or on ``fault`` (timeout,
tracking error, lost feedback...), which leads to held.

Every (state, intent) pair has a defined outcome: ``refusal`` returns why an intent is
refused (a code and a text), or None when the machine accepts it. The table is exhaustive
and tested, so the machine never raises for an intent and never performs a transition the
table forbids.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from transitions import Machine

STATES: tuple[str, ...] = (
    "sit", "standing_up", "stand", "sitting_down", "initiation", "walk", "completion", "held",
)
INTENTS: tuple[str, ...] = (
    "stand", "sit", "walk", "stop", "speed_up", "slow_down", "maintain",
)
MOVING_STATES = frozenset({"standing_up", "sitting_down", "initiation", "walk", "completion"})
WALKING_STATES = frozenset({"initiation", "walk", "completion"})

TRANSITIONS: list[dict[str, Any]] = [
    # voice intents
    {"trigger": "stand", "source": "sit", "dest": "standing_up"},
    {"trigger": "stand", "source": "held", "dest": "standing_up"},  # recovery, latch cleared
    {"trigger": "sit", "source": "stand", "dest": "sitting_down"},
    {"trigger": "sit", "source": "held", "dest": "sitting_down"},  # recovery, latch cleared
    {"trigger": "walk", "source": "stand", "dest": "initiation"},
    {"trigger": "stop", "source": ["initiation", "walk"], "dest": "completion"},
    {"trigger": "speed_up", "source": "walk", "dest": None},  # internal: Omega_n, A_n change
    {"trigger": "slow_down", "source": "walk", "dest": None},
    {"trigger": "maintain", "source": [s for s in STATES if s != "held"], "dest": None},
    {"trigger": "maintain", "source": "held", "dest": None},
    # closed-loop completion of a motion
    {"trigger": "motion_done", "source": "standing_up", "dest": "stand"},
    {"trigger": "motion_done", "source": "sitting_down", "dest": "sit"},
    {"trigger": "motion_done", "source": "initiation", "dest": "walk"},
    {"trigger": "motion_done", "source": "completion", "dest": "stand"},
    # supervision
    {"trigger": "controlled_stop", "source": ["initiation", "walk"], "dest": "completion"},
    {"trigger": "fault", "source": "*", "dest": "held"},
    {"trigger": "reset_to_sit", "source": "held", "dest": "sit"},
    {"trigger": "reset_to_stand", "source": "held", "dest": "stand"},
]

_WALKING_NO = "while walking the exoskeleton does not {}; say 'stop' first"


class Refusal(NamedTuple):
    """Why an intent is refused: ``code`` names the kind (the spoken confirmation and the
    counters key on it, appliance.feedback.outcomes), ``text`` explains it for the log."""

    code: str
    text: str


_R = Refusal
_REFUSALS: dict[tuple[str, str], Refusal] = {
    ("sit", "sit"): _R("already_sitting", "already sitting"),
    ("sit", "walk"): _R("stand_first", "walking starts only from standing; say 'stand up' "
                        "first"),
    ("sit", "stop"): _R("not_walking", "not walking"),
    ("standing_up", "stand"): _R("already_standing", "already standing up"),
    ("standing_up", "sit"): _R("still_moving", "standing up; sit down once standing"),
    ("standing_up", "walk"): _R("still_moving", "standing up; walk once standing"),
    ("standing_up", "stop"): _R("still_moving", "a sit-to-stand is not stopped half-way "
                                "(unstable posture); use the e-stop button to hold"),
    ("stand", "stand"): _R("already_standing", "already standing"),
    ("stand", "stop"): _R("not_walking", "not walking"),
    ("sitting_down", "sit"): _R("already_sitting", "already sitting down"),
    ("sitting_down", "stand"): _R("still_moving", "sitting down; stand up once seated"),
    ("sitting_down", "walk"): _R("stand_first", "walking starts only from standing"),
    ("sitting_down", "stop"): _R("still_moving", "a stand-to-sit is not stopped half-way "
                                 "(unstable posture); use the e-stop button to hold"),
    ("initiation", "stand"): _R("not_while_walking", _WALKING_NO.format("stand")),
    ("initiation", "sit"): _R("not_while_walking", _WALKING_NO.format("sit")),
    ("initiation", "walk"): _R("already_walking", "already walking (the walking trajectory "
                               "is not restarted)"),
    ("walk", "stand"): _R("not_while_walking", _WALKING_NO.format("stand")),
    ("walk", "sit"): _R("not_while_walking", _WALKING_NO.format("sit")),
    ("walk", "walk"): _R("already_walking", "already walking (the walking trajectory is not "
                         "restarted)"),
    ("completion", "stand"): _R("already_stopping", "already stopping; standing follows"),
    ("completion", "sit"): _R("still_moving", "stopping; sit down once standing"),
    ("completion", "walk"): _R("still_moving", "stopping; say 'walk' again once standing"),
    ("completion", "stop"): _R("already_stopping", "already stopping"),
}
_SPEED_ONLY_WALKING = _R("not_walking", "speed changes only while walking")
_SPEED_INITIATION = _R("still_moving", "speed changes once walking has fully started")
#: Every code ``refusal`` can return (the controller and the motion process add their own:
#: appliance.feedback.outcomes.REFUSAL_CODES has them all).
FSM_REFUSAL_CODES: frozenset[str] = frozenset(
    {r.code for r in _REFUSALS.values()} | {"not_walking", "still_moving", "unknown_intent",
                                            "holding", "posture_unknown"})


def refusal(state: str, intent: str, *, latched: bool = False,
            fault_reason: str = "") -> Refusal | None:
    """Why ``intent`` is refused in ``state`` (None: accepted by the machine)."""
    if intent not in INTENTS:
        return _R("unknown_intent", f"unknown intent {intent!r}")
    if state == "held":
        if latched:
            why = f" ({fault_reason})" if fault_reason else ""
            return _R("holding", f"holding after a fault{why}; reset first")
        if intent in ("stand", "sit", "maintain"):
            return None
        return _R("posture_unknown", "posture unknown after a fault; say 'stand up' or "
                  "'sit down'")
    if intent in ("speed_up", "slow_down") and state != "walk":
        return _SPEED_INITIATION if state == "initiation" else _SPEED_ONLY_WALKING
    return _REFUSALS.get((state, intent))


def refusal_reason(state: str, intent: str, *, latched: bool = False,
                   fault_reason: str = "") -> str | None:
    """The text of ``refusal`` (None: accepted by the machine)."""
    r = refusal(state, intent, latched=latched, fault_reason=fault_reason)
    return None if r is None else r.text


class FsmModel:
    """The object ``transitions`` drives; trigger methods are added to it by the Machine."""

    state: str


def build_machine(model: object, initial: str, *, machine_cls: type[Machine] = Machine,
                  **kwargs: Any) -> Machine:
    if initial not in STATES:
        raise ValueError(f"unknown initial state {initial!r}")
    return machine_cls(model=model, states=list(STATES), transitions=TRANSITIONS,
                       initial=initial, auto_transitions=False, ignore_invalid_triggers=False,
                       **kwargs)


def state_diagram_mermaid() -> str:
    """The state diagram, generated from the machine definition itself (for docs)."""
    from transitions.extensions.diagrams import GraphMachine

    model = FsmModel()
    machine = build_machine(model, "sit", machine_cls=GraphMachine, graph_engine="mermaid",
                            show_conditions=False)
    graph: Any = machine.get_graph()
    return str(graph.draw(None))
