"""rclpy QoS profiles from the contract's plain-data QoS (`interfaces.QosSpec`).

The one place a QosSpec becomes an rclpy QoSProfile (keep-last history of `depth`; reliable or
best effort; transient-local or volatile), used by the guidance node, the sim node and the
recorder, so both ends of a topic get the same profile.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from deorbit_guidance.interfaces import QosSpec


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy QoSProfile of `spec`."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(spec.depth),
                      reliability=ReliabilityPolicy.RELIABLE if spec.reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                      else DurabilityPolicy.VOLATILE)
