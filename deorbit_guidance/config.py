"""Guidance configuration: one validated object built from CLI options or ROS parameters.

`GuidanceConfig.from_params(flat_dict)` / `.to_params()` use flat, unit-carrying names so
the same keys work as ROS parameters (config/*.yaml), CLI options and bag metadata.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import attrgetter

from .budget import Budget
from .constants import (
    PROFILE_EI_CONSTRAINTS,
    PROFILES,
    SITES,
    VEHICLES,
    EIConstraints,
    GuidanceLimits,
    ParamSpec,
    Profile,
    Site,
    TargetingFunctions,
    Vehicle,
)
from .sequences import CHOICES as SEQUENCE_CHOICES
from .targets import SET_NAMES, TargetSpec

GRAVITY_CHOICES = ("kepler", "j2")
MODE_CHOICES = ("optimal", "shuttle")     # optimal guidance | Shuttle-style targeting (Tempelman 1973)
METHOD_CHOICES = ("indirect", "convex")   # optimal solver: multiple shooting | SOCP (deorbit_guidance/convex)
COLD_FALLBACK_CHOICES = ("none", "convex")  # the indirect cold start's fallback (docs/convex.md, fallback)
CROSSRANGE_CHOICES = ("plane", "target")  # profile.crossrange (constants.Profile)


class ConfigError(ValueError):
    """A configuration value is out of range or unknown (message says which)."""


# guidance.opportunity (planning/opportunities.py, docs/opportunities.md); None = the profile's
PROFILE_OPPORTUNITY = {"standard": "cheapest", "thesis": "thesis"}
OPPORTUNITY_CHOICES = "thesis, cheapest, earliest, index:N (N >= 0), not_before:T (T s of sim time)"


@dataclass(frozen=True)
class OpportunityPolicy:
    """How the deorbit opportunity is chosen: `thesis` (the thesis's rule, no opportunity
    model: the first crossrange window after the target point's manual coast, least burn
    across it), `cheapest`, `earliest`, `index:N`, `not_before:T`."""
    kind: str
    value: float = 0.0

    @property
    def text(self) -> str:
        if self.kind == "index":
            return f"index:{int(self.value)}"
        if self.kind == "not_before":
            return f"not_before:{self.value:g}"
        return self.kind


def parse_opportunity(text) -> OpportunityPolicy:
    """`guidance.opportunity` as an OpportunityPolicy; ConfigError naming the choices otherwise."""
    kind, _, arg = str(text).strip().partition(":")
    if kind in ("thesis", "cheapest", "earliest") and not arg:
        return OpportunityPolicy(kind)
    if kind == "index" and arg.isdigit():
        return OpportunityPolicy("index", float(int(arg)))
    if kind == "not_before":
        try:
            t = float(arg)
        except ValueError:
            t = math.nan
        if math.isfinite(t):
            return OpportunityPolicy("not_before", t)
    raise ConfigError(f"guidance.opportunity must be one of {OPPORTUNITY_CHOICES}; got {text!r}")


# `<group>.name` selects a preset (constants.VEHICLES / SITES / PROFILES) -> the key prefixes
# that preset sets (a parameter group the profile presets too belongs under "profile")
PRESET_GROUPS = {"vehicle": ("vehicle.",), "site": ("site.",), "profile": ("profile.", "ei_constraints.")}


def _site(params: dict, p: dict) -> Site:
    """The landing site: a known name alone is looked up in constants.SITES; a name that is
    not known needs site.lat_deg and site.lon_deg (a custom site); coordinates without a name
    make a site named 'custom' (so an unknown name never silently flies to the default)."""
    given = [k for k in ("site.lat_deg", "site.lon_deg") if k in params]
    if "site.name" in params and not given:
        name = str(params["site.name"])
        if name not in SITES:
            raise ConfigError(f"unknown site {name!r}; known: {', '.join(SITES)} "
                              f"(or give site.lat_deg and site.lon_deg for a custom site)")
        return SITES[name]
    if given and len(given) < 2 and "site.name" not in params:
        raise ConfigError("a custom site needs both site.lat_deg and site.lon_deg")
    name = str(params.get("site.name", "custom" if given else p["site.name"]))
    return Site(name, _float(p["site.lat_deg"], "site.lat_deg"), _float(p["site.lon_deg"], "site.lon_deg"))


def _opportunity(params: dict, p: dict) -> str:
    """guidance.opportunity: as given, else the preset of a profile chosen by name, else base's."""
    if "guidance.opportunity" not in params and params.get("profile.name") in PROFILE_OPPORTUNITY:
        return PROFILE_OPPORTUNITY[params["profile.name"]]
    return str(p["guidance.opportunity"])


def _float(value, name: str) -> float:
    """A float parameter: floats and integer values (35 for 35.0); bools and text refused."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    return float(value)


def merge_params(base: dict, changes: dict) -> dict:
    """Explicit parameters `base` with `changes` applied as the user meant them.

    Explicit means given (by a parameter file, the command line, a set-parameters call or a
    bag's recorded configuration), whatever the value: a value equal to the default is not
    dropped (profile.name: thesis with profile.earth_angle_deg: 0.0 stays at 0 deg). A change
    of `<group>.name` (vehicle, site, profile) selects that preset again, so the group's other
    keys of `base` go unless `changes` gives them too.
    """
    out = dict(base)
    for group, prefixes in PRESET_GROUPS.items():
        if f"{group}.name" in changes:
            for k in [k for k in out if k.startswith(prefixes) and k not in changes]:
                del out[k]
    out.update(changes)
    return out


@dataclass(frozen=True)
class GuidanceConfig:
    vehicle: Vehicle = field(default_factory=lambda: VEHICLES["shuttle-oms"])
    site: Site = field(default_factory=lambda: SITES["ksc"])
    profile: Profile = field(default_factory=lambda: PROFILES["standard"])
    targets: TargetSpec = field(default_factory=TargetSpec)
    sequence: str = "CBC"
    limits: GuidanceLimits = field(default_factory=GuidanceLimits)
    gravity: str = "kepler"
    mode: str = "optimal"
    method: str = "indirect"
    # operational EI constraints; None = the profile's preset (on for standard, off for thesis)
    ei_constraints: EIConstraints | None = None
    # a failed (or over-long) indirect cold start of BC is started from the convex plan
    cold_fallback: str = "none"
    # how the deorbit opportunity is chosen (parse_opportunity); None = the profile's preset
    opportunity: str | None = None

    def __post_init__(self):
        if self.ei_constraints is None:
            object.__setattr__(self, "ei_constraints",
                               PROFILE_EI_CONSTRAINTS.get(self.profile.name, PROFILE_EI_CONSTRAINTS["standard"]))
        if self.opportunity is None:
            object.__setattr__(self, "opportunity", PROFILE_OPPORTUNITY.get(self.profile.name, "cheapest"))
        object.__setattr__(self, "opportunity", parse_opportunity(self.opportunity).text)
        ec = self.ei_constraints
        assert ec is not None
        if not (all(math.isfinite(x) for x in (ec.ei_range_min_rad, ec.ei_range_max_rad, ec.min_final_coast_s,
                                                ec.floor_altitude_m))
                and 0.0 <= ec.ei_range_min_rad < ec.ei_range_max_rad <= math.pi
                and ec.min_final_coast_s >= 0.0 and 0.0 <= ec.floor_altitude_m <= self.targets.ei_altitude_m):
            raise ConfigError("ei_constraints: need 0 <= ei_range_min_rad < ei_range_max_rad <= pi, "
                              "min_final_coast_s >= 0 and 0 <= floor_altitude_m <= targets.ei_altitude_m")
        if self.mode not in MODE_CHOICES:
            raise ConfigError(f"guidance mode must be one of {', '.join(MODE_CHOICES)}, got {self.mode!r}")
        if self.method not in METHOD_CHOICES:
            raise ConfigError(f"guidance method must be one of {', '.join(METHOD_CHOICES)}, got {self.method!r}")
        if self.cold_fallback not in COLD_FALLBACK_CHOICES:
            raise ConfigError(f"guidance cold_fallback must be one of {', '.join(COLD_FALLBACK_CHOICES)}, "
                              f"got {self.cold_fallback!r}")
        if self.sequence not in SEQUENCE_CHOICES:
            raise ConfigError(f"sequence must be one of {', '.join(SEQUENCE_CHOICES)}, got {self.sequence!r}")
        if self.gravity not in GRAVITY_CHOICES:
            raise ConfigError(f"guidance gravity must be one of {', '.join(GRAVITY_CHOICES)}, got {self.gravity!r}")
        v = self.vehicle
        for name, val in (("thrust_n", v.thrust_n), ("mass_flow_kgps", v.mass_flow_kgps),
                          ("mass_kg", v.mass_kg), ("isp_s", v.isp_s)):
            if not (math.isfinite(val) and val > 0):
                raise ConfigError(f"vehicle.{name} must be a positive finite number, got {val!r}")
        if not (0 <= v.dry_mass_kg < v.mass_kg):
            raise ConfigError("vehicle.dry_mass_kg must be in [0, mass_kg)")
        if not (-90 <= self.site.lat_deg <= 90 and -180 <= self.site.lon_deg <= 360):
            raise ConfigError("site latitude must be in [-90, 90] deg and longitude in [-180, 360] deg")
        lim = self.limits
        if not (lim.crossrange_tol_m > 0 and 0 < lim.burn_time_min_s < lim.burn_time_max_s):
            raise ConfigError("limits: crossrange_tol_m > 0 and 0 < burn_time_min_s < burn_time_max_s required")
        for name in ("max_apoapsis_altitude_m", "first_plan_wall_s", "first_plan_max_iterations",
                     "resolve_wall_s", "resolve_max_iterations"):
            val = getattr(lim, name)
            if not (isinstance(val, (int, float)) and val > 0 and not math.isnan(val)):
                raise ConfigError(f"limits.{name} must be > 0, got {val!r}")
        if self.profile.crossrange not in CROSSRANGE_CHOICES:
            raise ConfigError("profile.crossrange must be 'plane' or 'target'")
        if not (self.profile.mu_m3ps2 > 0):
            raise ConfigError("profile.mu_m3ps2 must be positive")

    @property
    def opportunity_policy(self) -> OpportunityPolicy:
        return parse_opportunity(self.opportunity)

    def first_plan_budget(self):
        """A fresh compute budget for the first plan (outer loop), from the limits."""
        return Budget(self.limits.first_plan_wall_s, self.limits.first_plan_max_iterations, "the first plan")

    def resolve_budget(self):
        """A fresh compute budget for one re-solve of the guidance cycle."""
        return Budget(self.limits.resolve_wall_s, self.limits.resolve_max_iterations, "the re-solve")

    # --- flat parameters (ROS / CLI / bag metadata) ----------------------------------------
    def to_params(self) -> dict:
        """The flat parameters of this configuration, one per PARAMETERS row, in that order."""
        return {spec.name: get(self) for spec, get in _GETTERS}

    @classmethod
    def from_params(cls, params: dict, base: "GuidanceConfig | None" = None) -> "GuidanceConfig":
        """Build from flat parameters; unknown keys raise ConfigError; missing keys keep `base`."""
        base = base or cls()
        known = base.to_params()
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ConfigError(f"unknown parameter(s): {', '.join(unknown)}")
        p = dict(known)
        p.update(params)
        for name, value in params.items():
            problem = SPECS[name].problem(value)
            if problem:
                raise ConfigError(problem)
        try:
            if "vehicle.name" in params and params["vehicle.name"] in VEHICLES and not any(
                    k.startswith("vehicle.") and k != "vehicle.name" for k in params):
                vehicle = VEHICLES[params["vehicle.name"]]
            else:
                vehicle = Vehicle(str(p["vehicle.name"]), float(p["vehicle.thrust_n"]),
                                  float(p["vehicle.mass_flow_kgps"]), float(p["vehicle.mass_kg"]),
                                  float(p["vehicle.isp_s"]), float(p["vehicle.dry_mass_kg"]))
            site = _site(params, p)
            if "profile.name" in params and params["profile.name"] not in PROFILES and not any(
                    k.startswith("profile.") and k != "profile.name" for k in params):
                raise ConfigError(f"unknown profile {params['profile.name']!r}; known: {', '.join(PROFILES)}")
            pbase = PROFILES.get(str(p["profile.name"]), base.profile)
            if "profile.name" in params and params["profile.name"] in PROFILES:
                # choosing a named profile resets its fields unless they are given too
                for key, val in (("profile.mu_m3ps2", pbase.mu_m3ps2), ("profile.earth_angle_deg", pbase.earth_angle_deg),
                                 ("profile.crossrange", pbase.crossrange)):
                    if key not in params:
                        p[key] = val
            profile = Profile(str(p["profile.name"]), float(p["profile.mu_m3ps2"]),
                              float(p["profile.earth_angle_deg"]), str(p["profile.crossrange"]))
            tf = TargetingFunctions(float(p["targets.gamma_slope_deg_per_rad"]), float(p["targets.gamma_offset_deg"]),
                                    float(p["targets.speed_slope_ftps_per_rad"]), float(p["targets.speed_offset_ftps"]),
                                    float(p["targets.theta_lo_rad"]), float(p["targets.theta_hi_rad"]),
                                    float(p["targets.smooth_rad"]))
            targets = TargetSpec(str(p["targets.set"]), float(p["targets.ei_altitude_m"]), float(p["targets.speed_mps"]),
                                 float(p["targets.fpa_deg"]), float(p["targets.range_angle_rad"]), tf,
                                 float(p["targets.relation_slope_mps_per_deg"]), float(p["targets.relation_offset_mps"]),
                                 float(p["targets.line_c1_mps"]), float(p["targets.line_c2"]))
            limits = GuidanceLimits(float(p["limits.crossrange_tol_m"]), float(p["limits.burn_time_min_s"]),
                                    float(p["limits.burn_time_max_s"]), float(p["limits.search_step_s"]),
                                    max_apoapsis_altitude_m=float(p["limits.max_apoapsis_altitude_m"]),
                                    first_plan_wall_s=float(p["limits.first_plan_wall_s"]),
                                    first_plan_max_iterations=float(p["limits.first_plan_max_iterations"]),
                                    resolve_wall_s=float(p["limits.resolve_wall_s"]),
                                    resolve_max_iterations=float(p["limits.resolve_max_iterations"]))
            if ("profile.name" in params and params["profile.name"] in PROFILES
                    and not any(k.startswith("ei_constraints.") for k in params)):
                ei_constraints = PROFILE_EI_CONSTRAINTS[params["profile.name"]]   # the profile's preset
            else:
                ei_constraints = EIConstraints(float(p["ei_constraints.ei_range_min_rad"]),
                                               float(p["ei_constraints.ei_range_max_rad"]),
                                               float(p["ei_constraints.min_final_coast_s"]),
                                               float(p["ei_constraints.floor_altitude_m"]))
            return cls(vehicle, site, profile, targets, str(p["guidance.sequence"]), limits, str(p["guidance.gravity"]),
                       str(p["guidance.mode"]), str(p["guidance.method"]), ei_constraints,
                       cold_fallback=str(p["guidance.cold_fallback"]),
                       opportunity=_opportunity(params, p))
        except ConfigError:
            raise
        except (TypeError, ValueError) as exc:
            raise ConfigError(str(exc)) from None


_BIG = 1e9
# One row per GuidanceConfig parameter: (name, attribute of GuidanceConfig, unit, description,
# choices, (low, high) inclusive or None). The default is the attribute of GuidanceConfig() (the
# presets of constants.py); the row order is to_params', the yaml's and the doc table's.
_ROWS: tuple = (
    ("vehicle.name", "vehicle.name", "", f"vehicle preset ({', '.join(VEHICLES)}) or a custom name; "
     "alone it selects the preset", (), None),
    ("vehicle.thrust_n", "vehicle.thrust_n", "N", "engine thrust", (), (1e-6, _BIG)),
    ("vehicle.mass_flow_kgps", "vehicle.mass_flow_kgps", "kg/s",
     "engine mass flow: the mass model (m = m0 - mass_flow x burn time)", (), (1e-9, 1e6)),
    ("vehicle.mass_kg", "vehicle.mass_kg", "kg", "initial (largest accepted) mass", (), (1e-6, _BIG)),
    ("vehicle.isp_s", "vehicle.isp_s", "s", "specific impulse: reported delta-V only, not the mass model",
     (), (1e-6, 1e5)),
    ("vehicle.dry_mass_kg", "vehicle.dry_mass_kg", "kg", "dry mass: burning stops there", (), (0.0, _BIG)),
    ("site.name", "site.name", "", f"landing site ({', '.join(SITES)}); an unknown name needs "
     "lat_deg and lon_deg", (), None),
    ("site.lat_deg", "site.lat_deg", "deg", "landing site geodetic latitude", (), (-90.0, 90.0)),
    ("site.lon_deg", "site.lon_deg", "deg", "landing site east longitude", (), (-180.0, 360.0)),
    ("profile.name", "profile.name", "", f"conventions preset ({', '.join(PROFILES)}); alone it "
     "selects the preset", (), None),
    ("profile.mu_m3ps2", "profile.mu_m3ps2", "m^3/s^2", "gravitational parameter of the guidance",
     (), (1e13, 1e15)),
    ("profile.earth_angle_deg", "profile.earth_angle_deg", "deg", "Greenwich sidereal angle at stamp 0",
     (), (-360.0, 360.0)),
    ("profile.crossrange", "profile.crossrange", "", "crossrange definition at EI (docs/conventions.md)",
     CROSSRANGE_CHOICES, None),
    ("targets.set", "targets.name", "", "EI target set (docs/targets.md)", SET_NAMES, None),
    ("targets.ei_altitude_m", "targets.ei_altitude_m", "m", "EI altitude above R_ref", (), (1.0, 1e6)),
    ("targets.speed_mps", "targets.speed_mps", "m/s", "set5: EI inertial speed", (), (1000.0, 12000.0)),
    ("targets.fpa_deg", "targets.fpa_deg", "deg", "set5: EI flight-path angle", (), (-90.0, 90.0)),
    ("targets.range_angle_rad", "targets.range_angle_rad", "rad", "set2/set4: EI range angle", (),
     (0.0, 2 * math.pi)),
    ("targets.gamma_slope_deg_per_rad", "targets.functions.gamma_slope_deg_per_rad", "deg/rad",
     "targeting function: flight-path-angle slope", (), None),
    ("targets.gamma_offset_deg", "targets.functions.gamma_offset_deg", "deg",
     "targeting function: flight-path-angle offset", (), None),
    ("targets.speed_slope_ftps_per_rad", "targets.functions.speed_slope_ftps_per_rad", "ft/s/rad",
     "targeting function: speed slope", (), None),
    ("targets.speed_offset_ftps", "targets.functions.speed_offset_ftps", "ft/s",
     "targeting function: speed offset", (), None),
    ("targets.theta_lo_rad", "targets.functions.theta_lo_rad", "rad",
     "targeting functions: constant below this range angle", (), None),
    ("targets.theta_hi_rad", "targets.functions.theta_hi_rad", "rad",
     "targeting functions: constant above this range angle", (), None),
    ("targets.smooth_rad", "targets.functions.smooth_rad", "rad",
     "targeting functions: half-width of the blended kinks (0 = sharp)", (), None),
    ("targets.relation_slope_mps_per_deg", "targets.relation_slope_mps_per_deg", "m/s/deg",
     "set2/set3: speed-FPA relation slope", (), None),
    ("targets.relation_offset_mps", "targets.relation_offset_mps", "m/s",
     "set2/set3: speed-FPA relation offset", (), None),
    ("targets.line_c1_mps", "targets.line_c1_mps", "m/s", "line: EI target line constant", (), None),
    ("targets.line_c2", "targets.line_c2", "", "line: EI target line slope", (), None),
    ("guidance.sequence", "sequence", "", "burn/coast arc sequence (auto: the outer loop chooses)",
     SEQUENCE_CHOICES, None),
    ("guidance.gravity", "gravity", "", "gravity model the guidance plans with", GRAVITY_CHOICES, None),
    ("guidance.mode", "mode", "", "optimal guidance or Shuttle-style targeting", MODE_CHOICES, None),
    ("guidance.method", "method", "", "optimal solver: multiple shooting or SOCP (docs/convex.md)",
     METHOD_CHOICES, None),
    ("guidance.cold_fallback", "cold_fallback", "", "fallback of a failed indirect cold start (docs/convex.md)",
     COLD_FALLBACK_CHOICES, None),
    ("guidance.opportunity", "opportunity", "", "which pass over the site is flown (docs/opportunities.md); "
     "default the profile's (cheapest standard, thesis thesis)", (), None),
    ("limits.crossrange_tol_m", "limits.crossrange_tol_m", "m", "acceptable crossrange at EI", (), (1e-3, 1e8)),
    ("limits.burn_time_min_s", "limits.burn_time_min_s", "s",
     "shortest admissible burn: a first plan with a shorter one is refused (FAULT)", (), (1e-6, 1e5)),
    ("limits.burn_time_max_s", "limits.burn_time_max_s", "s", "longest admissible burn", (), (1e-6, 1e5)),
    ("limits.search_step_s", "limits.search_step_s", "s", "manual-coast search step", (), (1e-3, 1e5)),
    ("limits.max_apoapsis_altitude_m", "limits.max_apoapsis_altitude_m", "m",
     "a state whose apoapsis altitude is above this is refused (FAULT)", (), (1.0, _BIG)),
    ("limits.first_plan_wall_s", "limits.first_plan_wall_s", "s",
     "wall-clock budget of the first plan (outer loop)", (), (1e-3, 1e6)),
    ("limits.first_plan_max_iterations", "limits.first_plan_max_iterations", "",
     "iteration (Jacobian evaluation) budget of the first plan", (), (1.0, _BIG)),
    ("limits.resolve_wall_s", "limits.resolve_wall_s", "s", "wall-clock budget of one re-solve", (),
     (1e-3, 1e6)),
    ("limits.resolve_max_iterations", "limits.resolve_max_iterations", "",
     "iteration budget of one re-solve", (), (1.0, _BIG)),
    ("ei_constraints.ei_range_min_rad", "ei_constraints.ei_range_min_rad", "rad",
     "EI range window, lower bound (docs/usable_ei.md)", (), (0.0, math.pi)),
    ("ei_constraints.ei_range_max_rad", "ei_constraints.ei_range_max_rad", "rad",
     "EI range window, upper bound", (), (0.0, math.pi)),
    ("ei_constraints.min_final_coast_s", "ei_constraints.min_final_coast_s", "s",
     "engine off at least this long before EI", (), (0.0, 1e5)),
    ("ei_constraints.floor_altitude_m", "ei_constraints.floor_altitude_m", "m",
     "no arc below this altitude before EI", (), (0.0, 1e6)),
)


def _spec(row, defaults: "GuidanceConfig") -> ParamSpec:
    name, attr, unit, text, choices, bounds = row
    lo, hi = bounds if bounds is not None else (None, None)
    extra = OPPORTUNITY_CHOICES if name == "guidance.opportunity" else ""
    return ParamSpec(name, attrgetter(attr)(defaults), unit, text, tuple(choices), lo, hi,
                     choices_text=extra)


_DEFAULTS = GuidanceConfig()
PARAMETERS: tuple[ParamSpec, ...] = tuple(_spec(row, _DEFAULTS) for row in _ROWS)
SPECS: dict[str, ParamSpec] = {s.name: s for s in PARAMETERS}
_GETTERS = tuple((spec, attrgetter(row[1])) for spec, row in zip(PARAMETERS, _ROWS, strict=True))
