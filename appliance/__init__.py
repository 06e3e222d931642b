"""exovoice: voice-commanded motion planning for the Technaid Exo-H3 exoskeleton.

Data flows one way: audio -> text -> intent -> FSM -> CPG -> setpoints -> limits -> CAN.
The motion core (``appliance.motion``) is pure and deterministic; hardware lives at the
edges (``appliance.can``, ``appliance.speech.capture``, ``appliance.panel``).
"""

__version__ = "0.1.0"
