"""Offered QoS profiles as rosbag2 stores them (metadata version 9: policy names, sec/nsec).

An MCAP channel carries them as ``offered_qos_profiles`` (a YAML list, block style);
metadata.yaml lists them per topic. rclpy profiles are turned into these dicts by the
recorder node (it needs rclpy); this module is plain data.
"""
from __future__ import annotations

from typing import List

import yaml

# rmw infinite duration, as rosbag2 writes it for Fast DDS
INFINITE_TIME = {"sec": 9223372036854775807, "nsec": 4294967295}


def qos_profile(history="keep_last", depth=10, reliability="reliable", durability="volatile",
                liveliness="automatic", deadline=None, lifespan=None, lease=None,
                avoid_ros_namespace_conventions=False) -> dict:
    """One offered QoS profile, in rosbag2 metadata version 9 form (policy names, sec/nsec)."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(deadline or INFINITE_TIME),
        "lifespan": dict(lifespan or INFINITE_TIME),
        "liveliness": liveliness,
        "liveliness_lease_duration": dict(lease or INFINITE_TIME),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: List[dict]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (YAML list, block style)."""
    if not profiles:
        return ""
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def parse_qos(text: str) -> List[dict]:
    """The profiles of an ``offered_qos_profiles`` string ([] if empty or not a YAML list)."""
    if not text:
        return []
    try:
        val = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return val if isinstance(val, list) else []
