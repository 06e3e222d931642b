"""The running appliance: the motion process, the voice process, the intent socket between
them, the systemd watchdog and the run log.

The motion core (``appliance.motion``) decides what the legs should do; this package decides
*when* it runs (a 100 Hz loop clocked by the exoskeleton), what reaches it (validated intents
from a Unix socket) and what happens when something around it fails (hold and latch).
"""
