"""The motion state machine of the paper's FSM figure, on the ``transitions`` library.

States: sit, standing_up, stand, sitting_down, initiation (locomotion initiation), walk,
completion (locomotion completion) and held (protective hold after a fault). The paper's
rules: walk only from stand; stop from walk goes through completion to stand; speed up / slow
down only while walking; while walking the exoskeleton does not sit, stand or restart the
walking trajectory. Motions end on ``motion_done``, which the controller fires only when the
*measured* joints have reached the target posture (closed loop), or on ``fault`` (timeout,
tracking error, lost feedback...), which leads to held.

Every (state, intent) pair has a defined outcome: ``refusal_reason`` returns why an intent is
refused, or None when the machine accepts it. The table is exhaustive and tested, so the
machine never raises for an intent and never performs a transition the table forbids.
"""

from __future__ import annotations

from typing import Any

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
_REFUSALS: dict[tuple[str, str], str] = {
    ("sit", "sit"): "already sitting",
    ("sit", "walk"): "walking starts only from standing; say 'stand up' first",
    ("sit", "stop"): "not walking",
    ("standing_up", "stand"): "already standing up",
    ("standing_up", "sit"): "standing up; sit down once standing",
    ("standing_up", "walk"): "standing up; walk once standing",
    ("standing_up", "stop"): "a sit-to-stand is not stopped half-way (unstable posture); "
                             "use the e-stop button to hold",
    ("stand", "stand"): "already standing",
    ("stand", "stop"): "not walking",
    ("sitting_down", "sit"): "already sitting down",
    ("sitting_down", "stand"): "sitting down; stand up once seated",
    ("sitting_down", "walk"): "walking starts only from standing",
    ("sitting_down", "stop"): "a stand-to-sit is not stopped half-way (unstable posture); "
                              "use the e-stop button to hold",
    ("initiation", "stand"): _WALKING_NO.format("stand"),
    ("initiation", "sit"): _WALKING_NO.format("sit"),
    ("initiation", "walk"): "already walking (the walking trajectory is not restarted)",
    ("walk", "stand"): _WALKING_NO.format("stand"),
    ("walk", "sit"): _WALKING_NO.format("sit"),
    ("walk", "walk"): "already walking (the walking trajectory is not restarted)",
    ("completion", "stand"): "already stopping; standing follows",
    ("completion", "sit"): "stopping; sit down once standing",
    ("completion", "walk"): "stopping; say 'walk' again once standing",
    ("completion", "stop"): "already stopping",
}
_SPEED_ONLY_WALKING = "speed changes only while walking"
_SPEED_INITIATION = "speed changes once walking has fully started"


def refusal_reason(state: str, intent: str, *, latched: bool = False,
                   fault_reason: str = "") -> str | None:
    """Why ``intent`` is refused in ``state`` (None: accepted by the machine)."""
    if intent not in INTENTS:
        return f"unknown intent {intent!r}"
    if state == "held":
        if latched:
            why = f" ({fault_reason})" if fault_reason else ""
            return f"holding after a fault{why}; reset first"
        if intent in ("stand", "sit", "maintain"):
            return None
        return "posture unknown after a fault; say 'stand up' or 'sit down'"
    if intent in ("speed_up", "slow_down") and state != "walk":
        return _SPEED_INITIATION if state == "initiation" else _SPEED_ONLY_WALKING
    return _REFUSALS.get((state, intent))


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
