"""The ``offered_qos_profiles`` of a bag's channels: the YAML rosbag2 >= Jazzy writes.

Policies are stored by their rmw names as strings, durations in ns.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import yaml

INFINITE_DURATION_NS = 2**63 - 1  # RMW_DURATION_INFINITE, as rosbag2 records it


# ----------------------------------------------------------------------------------------------- QoS
@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 stores it (durations in ns; policies by their rmw names)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_DURATION_NS
    lifespan_ns: int = INFINITE_DURATION_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_DURATION_NS
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The mapping rosbag2 (metadata version 9) writes for this profile."""

        def duration(ns: int) -> dict[str, int]:
            return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": duration(self.deadline_ns),
            "lifespan": duration(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": duration(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }


def qos_profiles_yaml(profiles: Iterable[QosProfile]) -> str:
    """The ``offered_qos_profiles`` channel-metadata text (a YAML sequence, as rosbag2's YAML::Dump)."""
    return yaml.safe_dump([p.to_dict() for p in profiles], sort_keys=False, default_flow_style=False)


def parse_qos_profiles(text: str) -> list[dict[str, Any]]:
    """Parse ``offered_qos_profiles`` text (any rosbag2 version) into plain dicts; '' or bad YAML -> []."""
    try:
        loaded = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        return []
    return [p for p in loaded if isinstance(p, dict)] if isinstance(loaded, list) else []
