"""The back-to-back contract on python-can's in-process ``virtual`` interface (host, no VM).

The demo and the unit tests run the appliance over this interface, so it must behave like
SocketCAN in what the appliance relies on; the same class runs on vcan0 in the VM.
"""

from __future__ import annotations

import uuid

from hil.backtoback import BackToBackContract


class TestVirtualBackToBack(BackToBackContract):
    interface = "virtual"

    def channel(self) -> str:
        # A private channel per test: virtual buses with the same name share frames.
        return f"hil-b2b-{uuid.uuid4().hex}"
