"""The back-to-back contract on python-can's ``socketcan`` interface over vcan (in the VM).

Beyond the shared checks: the receive filters must be applied by the kernel (CAN_RAW_FILTER),
not by python-can in user space, so frames the motion process does not read never wake it.
"""

from __future__ import annotations

import socket
import struct
from collections.abc import Callable

import can
import pytest

from hil.backtoback import QUIET_TIMEOUT_S, RECV_TIMEOUT_S, BackToBackContract

CAN_FRAME = struct.Struct("=IB3x8s")  # struct can_frame: id, dlc, pad, data


class TestSocketcanBackToBack(BackToBackContract):
    interface = "socketcan"
    _name = ""

    @pytest.fixture(autouse=True)
    def _private_vcan(self, fresh_vcan: Callable[[], str]) -> None:
        self._name = fresh_vcan()

    def channel(self) -> str:
        return self._name

    def test_filters_are_in_the_kernel(self) -> None:
        """Read the receiver's raw socket directly: filtered-out frames were never queued."""
        sender = self.open_bus(self._name)
        receiver = self.open_bus(
            self._name, can_filters=[{"can_id": 59, "can_mask": 0x7FF, "extended": False}]
        )
        try:
            raw = receiver.socket  # type: ignore[attr-defined]
            for arb in (50, 51, 70, 72, 59):
                sender.send(can.Message(arbitration_id=arb, data=[arb], is_extended_id=False))
            raw.settimeout(RECV_TIMEOUT_S)
            can_id, dlc, data = CAN_FRAME.unpack(raw.recv(CAN_FRAME.size))
            assert (can_id, dlc, data[:dlc]) == (59, 1, bytes([59]))
            raw.settimeout(QUIET_TIMEOUT_S)
            with pytest.raises(socket.timeout):
                raw.recv(CAN_FRAME.size)
        finally:
            sender.shutdown()
            receiver.shutdown()

    def test_interface_is_vcan_and_up(self) -> None:
        from hil.inside import vcan

        assert vcan.operstate(self._name) in {"up", "unknown"}  # vcan reports "unknown" when up
        with open(f"/sys/class/net/{self._name}/type") as fh:
            assert fh.read().strip() == "280"  # ARPHRD_CAN
