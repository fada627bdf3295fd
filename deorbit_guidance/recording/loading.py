"""A recorded run read back for replay and reports: its states, commands, EI report, the
guidance configuration it ran with and the target point(s) the guidance published
(GuidanceTarget, latched: one per fix or re-fix, with the geometry it measured EI with).

Topics are matched by their relative name (`interfaces.STATE_TOPIC` ...) in whatever namespace
they were recorded: `/deorbit/vehicle_state` (the root namespace, as `deorbit sim` records) and
`/sat1/deorbit/vehicle_state` both are the state topic. A bag that holds one topic in several
namespaces is refused (which run would be meant is not known).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from deorbit_guidance.config import ConfigError, GuidanceConfig, merge_params
from deorbit_guidance.constants import Site
from deorbit_guidance.interfaces import (
    COMMAND_TOPIC,
    EI_TOPIC,
    STATE_TOPIC,
    STATUS_TOPIC,
    TARGET_TOPIC,
    TOPIC_TYPES,
    qualified,
    stamp_to_s,
)
from deorbit_guidance.sequences import is_auto, sequence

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


@dataclass(frozen=True)
class Target:
    """One recorded GuidanceTarget: the target point the guidance fixed (at the state stamped
    t_s) and the geometry it measures EI with."""
    t_s: float
    unit: Tuple[float, float, float]
    sequence: str
    targets: str
    site_name: str
    site_lat_deg: float
    site_lon_deg: float
    earth_angle_deg: float
    omega_earth_radps: float
    r_ref_m: float
    ei_altitude_m: float
    mu_m3ps2: float
    crossrange: str
    profile: str
    plan_id: int

    @classmethod
    def from_message(cls, m) -> "Target":
        u = m.target_unit_eci
        return cls(stamp_to_s(m.header.stamp.sec, m.header.stamp.nanosec),
                   (float(u.x), float(u.y), float(u.z)), str(m.sequence), str(m.targets),
                   str(m.site_name), float(m.site_lat_deg), float(m.site_lon_deg),
                   float(m.earth_angle_deg), float(m.omega_earth_radps), float(m.r_ref_m),
                   float(m.ei_altitude_m), float(m.mu_m3ps2), str(m.crossrange), str(m.profile),
                   int(m.plan_id))

    def config_differences(self, config: GuidanceConfig) -> List[str]:
        """Where this target's geometry differs from `config` ('name recorded != config')."""
        p, site = config.profile, config.site
        pairs = [("targets", self.targets, config.targets.name),
                 ("site.lat_deg", self.site_lat_deg, float(site.lat_deg)),
                 ("site.lon_deg", self.site_lon_deg, float(site.lon_deg)),
                 ("profile.earth_angle_deg", self.earth_angle_deg, float(p.earth_angle_deg)),
                 ("profile.omega_earth_radps", self.omega_earth_radps, float(p.omega_earth_radps)),
                 ("profile.r_ref_m", self.r_ref_m, float(p.r_ref_m)),
                 ("targets.ei_altitude_m", self.ei_altitude_m,
                  float(config.targets.ei_altitude_m)),
                 ("profile.mu_m3ps2", self.mu_m3ps2, float(p.mu_m3ps2)),
                 ("profile.crossrange", self.crossrange, p.crossrange),
                 ("profile.name", self.profile, p.name)]
        out = [f"{k} {a!r} != {b!r}" for k, a, b in pairs if a != b]
        # the flown sequence: the configured one ("auto": any), or without its leading coast
        # when that is flown as part of the manual coast (J2-aware guidance: CBC -> BC)
        seq = config.sequence
        if not is_auto(seq) and self.sequence not in (seq, sequence(seq).inner):
            out.append(f"guidance.sequence {self.sequence!r} != {seq!r}")
        return out

    def measuring_config(self, config: GuidanceConfig) -> GuidanceConfig:
        """`config` with this target's site, profile geometry and EI altitude: what the
        guidance (and the plant's EI report) measured range angle and crossrange with."""
        profile = dataclasses.replace(
            config.profile, name=self.profile or config.profile.name, mu_m3ps2=self.mu_m3ps2,
            earth_angle_deg=self.earth_angle_deg, crossrange=self.crossrange,
            r_ref_m=self.r_ref_m, omega_earth_radps=self.omega_earth_radps)
        targets = dataclasses.replace(config.targets, ei_altitude_m=self.ei_altitude_m)
        site = Site(self.site_name, self.site_lat_deg, self.site_lon_deg)
        return dataclasses.replace(config, site=site, profile=profile, targets=targets)


@dataclass
class Recording:
    bag_dir: Path
    run_config: Dict[str, object]          # decoded (JSON values parsed)
    guidance_params: Dict[str, object]
    states: List[State]
    commands: Dict[tuple, list]            # state_stamp (sec, nanosec) -> [ThrustCommand]
    ei: Optional[object]                   # EntryInterfaceReport or None
    statuses: List[object] = field(default_factory=list)
    targets: List[Target] = field(default_factory=list)     # in stamp order

    @property
    def first_target(self) -> Optional[Target]:
        """The target the guidance fixed first (at its first plan), None if none recorded."""
        return self.targets[0] if self.targets else None

    @property
    def target_at_ei(self) -> Optional[Target]:
        """The target in force at EI: the last one fixed at or before the EI time."""
        if not self.targets:
            return None
        t_ei = self.ei.time_s if self.ei is not None else math.inf
        before = [t for t in self.targets if t.t_s <= t_ei]
        return before[-1] if before else self.targets[-1]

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

    states, commands, ei, statuses, targets = [], {}, None, [], []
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
        elif topic == TARGET_TOPIC:
            targets.append(Target.from_message(msg))
    if not states:
        raise ReplayError(f"{bag}: no {qualified(STATE_TOPIC)} messages")
    states.sort(key=lambda s: s.stamp)
    if need_ei and ei is None:
        raise ReplayError(f"{bag}: no {qualified(EI_TOPIC)} message (the run did not finish?)")
    targets.sort(key=lambda t: t.t_s)
    return Recording(bag, run_config, params, states, commands, ei, statuses, targets)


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
