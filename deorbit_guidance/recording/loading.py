"""A recorded run read back for replay and reports: its states, commands, EI report and the
guidance configuration it ran with.

Topics are matched by their relative name (`interfaces.STATE_TOPIC` ...) in whatever namespace
they were recorded: `/deorbit/vehicle_state` (the root namespace, as `deorbit sim` records) and
`/sat1/deorbit/vehicle_state` both are the state topic. A bag that holds one topic in several
namespaces is refused (which run would be meant is not known).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

from deorbit_guidance.config import ConfigError, GuidanceConfig, merge_params
from deorbit_guidance.interfaces import (
    COMMAND_TOPIC,
    EI_TOPIC,
    STATE_TOPIC,
    STATUS_TOPIC,
    TOPIC_TYPES,
    qualified,
    stamp_to_s,
)

from .bagdir import RUN_CONFIG_RECORD
from .errors import BagError, ReplayError
from .reader import bag_topics, read_bag, read_metadata


@dataclass
class State:
    """One recorded VehicleState (t_s from its header stamp)."""
    t_s: float
    stamp: tuple
    frame_id: str
    r: tuple
    v: tuple
    mass_kg: float
    engine_on: bool


@dataclass
class Recording:
    bag_dir: Path
    run_config: Dict[str, object]          # decoded (JSON values parsed)
    guidance_params: Dict[str, object]
    states: List[State]
    commands: Dict[tuple, list]            # state_stamp (sec, nanosec) -> [ThrustCommand]
    ei: Optional[object]                   # EntryInterfaceReport or None
    statuses: List[object] = field(default_factory=list)

    @property
    def case(self) -> str:
        return str(self.run_config.get("case", ""))

    @property
    def plant_gravity(self) -> str:
        return str(self.run_config.get("plant_gravity", "kepler"))

    def missing_states(self) -> int:
        """States the recorder did not get: lockstep states come every step_s from t = 0
        until EI (the last one is the state before the EI crossing)."""
        step = float(self.run_config.get("step_s", 1.0) or 1.0)
        end = self.ei.time_s if self.ei is not None else self.states[-1].t_s
        expected = int(math.floor(end / step + 1e-9)) + 1
        return max(0, expected - len(self.states))

    def unanswered_states(self) -> int:
        return sum(1 for s in self.states if not self.commands.get(s.stamp))


def relative_topic(name: str) -> Optional[str]:
    """The contract topic (relative name) a recorded topic name is, in any namespace, or None."""
    for topic in TOPIC_TYPES:
        if name == qualified(topic) or name.endswith("/" + topic):
            return topic
    return None


def match_topics(recorded, bag="bag") -> Dict[str, str]:
    """{recorded name: relative contract topic} of the contract topics in `recorded`."""
    out: Dict[str, str] = {}
    seen: Dict[str, str] = {}
    for name in sorted(recorded):
        rel = relative_topic(name)
        if rel is None:
            continue
        if rel in seen:
            raise ReplayError(f"{bag}: {rel} is recorded in several namespaces ({seen[rel]}, "
                              f"{name}): cannot tell which run to replay")
        seen[rel] = name
        out[name] = rel
    return out


def _decode(value: str):
    try:
        return json.loads(value)
    except (TypeError, ValueError):
        return value


def _expected_class(topic: str) -> str:
    return TOPIC_TYPES[topic].rsplit("/", 1)[1]


def load_recording(bag_dir, need_ei: bool = True) -> Recording:
    """Reads a bag; ReplayError for a missing/unfinished/garbage bag, wrong types, no config."""
    bag = Path(bag_dir)
    if not bag.exists():
        raise ReplayError(f"{bag}: no such bag directory")
    try:
        meta = read_metadata(bag)
        names = match_topics(bag_topics(bag), bag)
        messages = list(read_bag(bag, topics=list(names))) if names else []
    except (BagError, ReplayError) as exc:
        raise ReplayError(str(exc)) from None
    except Exception as exc:  # garbage inside a file that starts like MCAP
        raise ReplayError(f"{bag}: cannot read the bag ({type(exc).__name__}: {exc}); if the "
                          f"recorder was killed, run 'deorbit bag repair {bag}'") from None
    if RUN_CONFIG_RECORD not in meta:
        raise ReplayError(f"{bag}: no '{RUN_CONFIG_RECORD}' metadata record (not recorded by "
                          f"'deorbit sim --bag'?): cannot rebuild the guidance configuration")
    run_config = {k: _decode(v) for k, v in meta[RUN_CONFIG_RECORD].items()}
    params = run_config.get("guidance_params")
    if not isinstance(params, dict):
        raise ReplayError(f"{bag}: run configuration has no 'guidance_params' object")

    states, commands, ei, statuses = [], {}, None, []
    for name, _log_ns, msg in messages:
        topic = names[name]
        want = _expected_class(topic)
        got = type(msg).__name__
        if got != want or not type(msg).__module__.startswith("deorbit_msgs"):
            raise ReplayError(f"{bag}: topic {name} holds {type(msg).__module__}.{got}, "
                              f"expected deorbit_msgs/msg/{want}")
        if topic == STATE_TOPIC:
            st = msg.header.stamp
            states.append(State(stamp_to_s(st.sec, st.nanosec), (st.sec, st.nanosec),
                                msg.header.frame_id,
                                (msg.position_m.x, msg.position_m.y, msg.position_m.z),
                                (msg.velocity_mps.x, msg.velocity_mps.y, msg.velocity_mps.z),
                                float(msg.mass_kg), bool(msg.engine_on)))
        elif topic == COMMAND_TOPIC:
            key = (msg.state_stamp.sec, msg.state_stamp.nanosec)
            commands.setdefault(key, []).append(msg)
        elif topic == EI_TOPIC:
            if ei is None:
                ei = msg
        elif topic == STATUS_TOPIC:
            statuses.append(msg)
    if not states:
        raise ReplayError(f"{bag}: no {qualified(STATE_TOPIC)} messages")
    states.sort(key=lambda s: s.stamp)
    if need_ei and ei is None:
        raise ReplayError(f"{bag}: no {qualified(EI_TOPIC)} message (the run did not finish?)")
    return Recording(bag, run_config, params, states, commands, ei, statuses)


def parse_overrides(items) -> Dict[str, object]:
    """['key=value', ...] -> typed flat parameters (types of the GuidanceConfig defaults)."""
    defaults = GuidanceConfig().to_params()
    out: Dict[str, object] = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise ReplayError(f"--set needs key=value, got {item!r}")
        if key not in defaults:
            raise ReplayError(f"--set: unknown guidance parameter {key!r}; known: "
                              f"{', '.join(sorted(defaults))}")
        kind = type(defaults[key])
        if kind is float:
            try:
                val = float(text)
            except ValueError:
                raise ReplayError(f"--set {key}: not a number: {text!r}") from None
            if not math.isfinite(val):
                raise ReplayError(f"--set {key}: must be finite, got {text!r}")
            out[key] = val
        else:
            out[key] = text
    return out


def build_config(guidance_params: dict, overrides: Optional[dict] = None):
    """GuidanceConfig of the recorded parameters with `overrides` applied on top.

    Every recorded parameter is explicit (a value equal to a default is kept, so a preset
    cannot override it); an override of `<group>.name` selects that preset again
    (config.merge_params). A bag without guidance.opportunity was recorded when the thesis's
    rule chose the pass, so it replays with that rule."""
    recorded = dict(guidance_params)
    # recorded before guidance.opportunity existed: those runs chose by the thesis's rule
    recorded.setdefault("guidance.opportunity", "thesis")
    params = merge_params(recorded, dict(overrides or {}))
    try:
        return GuidanceConfig.from_params(params)
    except ConfigError as exc:
        raise ReplayError(f"guidance configuration: {exc}") from None
