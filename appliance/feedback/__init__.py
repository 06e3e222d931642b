"""Feedback in the headset: an earcon when the wake word is heard and a few spoken words for
every decision (accepted, refused and why, not understood, safety events).

The motion process decides and announces an *outcome* (``outcomes``) over a datagram socket
(``feedback_socket``); the voice process, which owns the headset, plays the prompt rendered
for it at build time (``prompt_render`` -> ``prompt_bank``) through ``player`` and keeps its
recogniser from acting on what it plays (``self_hearing``). Docs: docs/feedback.md.
"""
