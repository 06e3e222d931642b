"""Back-to-back tests of a python-can interface: one test class, several interfaces.

This follows python-can's own test layout (``test/back2back_test.py``): the same checks run
against every interface the appliance uses. Subclasses say how to open two buses on one
channel; the host runs them on python-can's in-process ``virtual`` interface (what the demo
uses without SocketCAN), the VM runs them on ``socketcan`` over vcan0 (what the appliance
uses on the Pi). Receive filters matter for the motion process: it reads only the H3
feedback IDs and relies on the kernel to drop the rest.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import can
import pytest

RECV_TIMEOUT_S = 2.0  # generous: Python is ~15x slower inside the VM
QUIET_TIMEOUT_S = 0.3  # how long "nothing arrives" is watched for


class BackToBackContract:
    """Send on one bus, receive on another bus on the same channel."""

    interface: str = ""

    def channel(self) -> str:
        raise NotImplementedError

    def open_bus(self, channel: str, **kwargs: Any) -> can.BusABC:
        return can.Bus(interface=self.interface, channel=channel, **kwargs)

    @pytest.fixture
    def pair(self) -> Iterator[tuple[can.BusABC, can.BusABC]]:
        channel = self.channel()
        sender = self.open_bus(channel)
        receiver = self.open_bus(channel)
        try:
            yield sender, receiver
        finally:
            sender.shutdown()
            receiver.shutdown()

    @staticmethod
    def drain(bus: can.BusABC) -> None:
        while bus.recv(timeout=0.05) is not None:
            pass

    def test_frame_arrives_unchanged(self, pair: tuple[can.BusABC, can.BusABC]) -> None:
        sender, receiver = pair
        sent = can.Message(arbitration_id=72, data=[1, 2, 3, 0xFD, 0x80, 0x7F],
                           is_extended_id=False)  # fmt: skip
        sender.send(sent)
        got = receiver.recv(timeout=RECV_TIMEOUT_S)
        assert got is not None, "frame not received"
        assert got.arbitration_id == 72
        assert not got.is_extended_id
        assert bytes(got.data) == bytes([1, 2, 3, 0xFD, 0x80, 0x7F])
        assert got.dlc == 6

    def test_every_length_and_order_kept(self, pair: tuple[can.BusABC, can.BusABC]) -> None:
        sender, receiver = pair
        sent = [
            can.Message(arbitration_id=0x100 + n, data=bytes(range(n)), is_extended_id=False)
            for n in range(9)
        ] * 5
        for msg in sent:
            sender.send(msg)
        got = [receiver.recv(timeout=RECV_TIMEOUT_S) for _ in sent]
        assert all(m is not None for m in got), "frames lost"
        assert [(m.arbitration_id, bytes(m.data)) for m in got if m is not None] == [
            (m.arbitration_id, bytes(m.data)) for m in sent
        ]

    def test_sender_does_not_hear_itself(self, pair: tuple[can.BusABC, can.BusABC]) -> None:
        sender, receiver = pair
        sender.send(can.Message(arbitration_id=85, data=[3], is_extended_id=False))
        assert receiver.recv(timeout=RECV_TIMEOUT_S) is not None
        assert sender.recv(timeout=QUIET_TIMEOUT_S) is None

    def test_timestamps_increase(self, pair: tuple[can.BusABC, can.BusABC]) -> None:
        sender, receiver = pair
        for i in range(3):
            sender.send(can.Message(arbitration_id=59, data=[i], is_extended_id=False))
            time.sleep(0.01)
        stamps = []
        for _ in range(3):
            msg = receiver.recv(timeout=RECV_TIMEOUT_S)
            assert msg is not None
            stamps.append(msg.timestamp)
        assert stamps == sorted(stamps) and stamps[0] < stamps[-1]

    def test_filter_passes_only_listed_ids(self) -> None:
        channel = self.channel()
        feedback_ids = [50, 51, 52, 53, 59]
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in feedback_ids]
        sender = self.open_bus(channel)
        receiver = self.open_bus(channel, can_filters=filters)
        try:
            sent_ids = [40, 50, 70, 51, 72, 52, 53, 85, 59, 0x7FF, 58]
            for arb in sent_ids:
                sender.send(can.Message(arbitration_id=arb, data=[arb & 0xFF],
                                        is_extended_id=False))  # fmt: skip
            got = []
            while (msg := receiver.recv(timeout=QUIET_TIMEOUT_S * 3)) is not None:
                got.append(msg.arbitration_id)
            assert got == [50, 51, 52, 53, 59]
        finally:
            sender.shutdown()
            receiver.shutdown()

    def test_mask_filter_and_refilter(self) -> None:
        channel = self.channel()
        sender = self.open_bus(channel)
        # 0x030-0x03F: a mask filter like one rule covering the H3's 50-59 (0x32-0x3B) range.
        receiver = self.open_bus(
            channel, can_filters=[{"can_id": 0x030, "can_mask": 0x7F0, "extended": False}]
        )
        try:
            for arb in (0x02F, 0x030, 0x03B, 0x040, 0x130):
                sender.send(can.Message(arbitration_id=arb, data=[], is_extended_id=False))
            got = []
            while (msg := receiver.recv(timeout=QUIET_TIMEOUT_S * 3)) is not None:
                got.append(msg.arbitration_id)
            assert got == [0x030, 0x03B]
            receiver.set_filters([{"can_id": 0x130, "can_mask": 0x7FF, "extended": False}])
            self.drain(receiver)
            for arb in (0x030, 0x130):
                sender.send(can.Message(arbitration_id=arb, data=[], is_extended_id=False))
            got = []
            while (msg := receiver.recv(timeout=QUIET_TIMEOUT_S * 3)) is not None:
                got.append(msg.arbitration_id)
            assert got == [0x130]
        finally:
            sender.shutdown()
            receiver.shutdown()
