"""Joint naming and order.

The order is the Exo-H3's wire order (every 6-byte command frame carries one byte per joint in
this order), so an index means the same thing from the planner down to the CAN frame.
Angles are degrees in the H3 convention: flexion positive, standing upright = 0.
"""

from __future__ import annotations

JOINTS: tuple[str, ...] = ("rh", "rk", "ra", "lh", "lk", "la")
JOINT_TYPES: tuple[str, ...] = ("hip", "knee", "ankle")
N_JOINTS = len(JOINTS)

#: joint type of each joint in JOINTS order (hip, knee, ankle, hip, knee, ankle)
TYPE_OF_JOINT: tuple[str, ...] = tuple(JOINT_TYPES[i % 3] for i in range(N_JOINTS))
#: leg of each joint in JOINTS order: 0 right, 1 left
LEG_OF_JOINT: tuple[int, ...] = tuple(i // 3 for i in range(N_JOINTS))
