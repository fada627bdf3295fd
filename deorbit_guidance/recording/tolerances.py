"""Replay tolerances: absolute limits per compared quantity, from defaults, a YAML file and
NAME=VALUE items.

    command.direction_deg      1e-4   deg   angle between recorded and replayed direction
    command.switch_after_s     0.01   s     switch time within the hold interval
    command.engine_on          0      -     engine on/off mismatches allowed
    command.valid              0      -     valid-flag mismatches allowed
    ei.time_s                  0.1    s
    ei.altitude_m              1.0    m
    ei.speed_mps               0.01   m/s
    ei.fpa_deg                 1e-4   deg
    ei.range_angle_rad         1.745e-6 rad (1e-4 deg)
    ei.crossrange_km           0.001  km (1 m)
    ei.burn_time_s             0.1    s
    ei.propellant_kg           0.01   kg
    ei.mass_kg                 0.01   kg
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict

import yaml

from .errors import ReplayError

DEFAULT_TOLERANCES: Dict[str, float] = {
    "command.direction_deg": 1e-4,
    "command.switch_after_s": 0.01,
    "command.engine_on": 0.0,
    "command.valid": 0.0,
    "ei.time_s": 0.1,
    "ei.altitude_m": 1.0,
    "ei.speed_mps": 0.01,
    "ei.fpa_deg": 1e-4,
    "ei.range_angle_rad": math.radians(1e-4),
    "ei.crossrange_km": 0.001,
    "ei.burn_time_s": 0.1,
    "ei.propellant_kg": 0.01,
    "ei.mass_kg": 0.01,
    # the recorded GuidanceTarget (replay recomputes it only to check it)
    "target.config": 0.0,           # fields of its geometry that differ from the run config
    "target.first_rad": 1e-9,       # first target point vs the replayed guidance's
    "target.at_ei_rad": 1e-9,       # the one in force at EI vs the re-flown guidance's last
}
UNITS = {"command.direction_deg": "deg", "command.switch_after_s": "s", "command.engine_on": "",
         "command.valid": "", "command.count": "", "ei.reached": "", "ei.time_s": "s",
         "ei.altitude_m": "m", "ei.speed_mps": "m/s", "ei.fpa_deg": "deg",
         "ei.range_angle_rad": "rad", "ei.crossrange_km": "km", "ei.burn_time_s": "s",
         "ei.propellant_kg": "kg", "ei.mass_kg": "kg", "target.config": "",
         "target.first_rad": "rad", "target.at_ei_rad": "rad"}
def load_tolerances(path=None, items=None) -> Dict[str, float]:
    """Defaults, then a YAML file (flat mapping name: value), then NAME=VALUE items."""
    tol = dict(DEFAULT_TOLERANCES)

    def put(name, value, where):
        name = str(name).strip()
        if name not in DEFAULT_TOLERANCES:
            raise ReplayError(f"{where}: unknown tolerance {name!r}; known: "
                              f"{', '.join(DEFAULT_TOLERANCES)}")
        try:
            val = float(value)
        except (TypeError, ValueError):
            raise ReplayError(f"{where}: tolerance {name} must be a number, got {value!r}") \
                from None
        if not (math.isfinite(val) and val >= 0.0):
            raise ReplayError(f"{where}: tolerance {name} must be finite and >= 0, got {val}")
        tol[name] = val

    if path:
        p = Path(path)
        if not p.is_file():
            raise ReplayError(f"--tolerances {path}: no such file")
        try:
            data = yaml.safe_load(p.read_text(encoding="utf-8"))
        except yaml.YAMLError as exc:
            raise ReplayError(f"--tolerances {path}: invalid YAML ({exc})".splitlines()[0]) \
                from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ReplayError(f"--tolerances {path}: must be a mapping of name: value")
        for k, v in data.items():
            put(k, v, f"--tolerances {path}")
    for item in items or ():
        k, sep, v = str(item).partition("=")
        if not sep:
            raise ReplayError(f"--tol needs NAME=VALUE, got {item!r}")
        put(k, v.strip(), "--tol")
    return tol
