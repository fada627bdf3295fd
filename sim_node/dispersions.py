"""Dispersions of a Monte Carlo run: the YAML spec, one seed per run, and the draws.

A spec (config/dispersions.yaml) lists each dispersed quantity with a distribution and the
source of its default:

    engine.thrust_scale: {dist: normal, mean: 1.0, sigma: 0.01, source: "..."}

Distributions: normal (mean, sigma), truncnormal (mean, sigma, low, high: resampled into
[low, high]), uniform (low, high), fixed (value). The navigation error *process* (bias + noise
or first-order Gauss-Markov) is not a per-run scalar: its parameters are in the `navigation`
section and its noise comes from the run's own stream (`stream(seed, "navigation.process")`).

Seeds: run i of a campaign with seed S flies with `run_seed(S, i)`, the first 64-bit word of
numpy's SeedSequence(S, spawn_key=(i,)) - the same as SeedSequence(S).spawn(...)[i] - so a run's
draws depend on (S, i) only, never on how many runs or workers there are. Each quantity draws
from a stream of its own, keyed by the CRC-32 of its name, so adding a quantity to the spec
does not change the draws of the others.
"""
from __future__ import annotations

import hashlib
import json
import math
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deorbit_guidance.share import share_path

DISTRIBUTIONS = ("normal", "truncnormal", "uniform", "fixed")
# every quantity a spec must give (the draws the plant and the navigation use)
QUANTITIES = (
    "navigation.initial.position_radial_m", "navigation.initial.position_along_m",
    "navigation.initial.position_cross_m", "navigation.initial.velocity_radial_mps",
    "navigation.initial.velocity_along_mps", "navigation.initial.velocity_cross_mps",
    "engine.thrust_scale", "engine.mass_flow_scale", "engine.pointing_pitch_deg",
    "engine.pointing_yaw_deg", "engine.ignition_delay_s", "engine.tailoff_impulse_ns",
    "vehicle.initial_mass_delta_kg",
)
NAV_MODELS = ("bias_noise", "gauss_markov", "none")
CORRIDOR_KEYS = ("fpa_err_deg", "speed_err_mps", "range_angle_rad", "crossrange_km")


class DispersionError(ValueError):
    """A dispersion spec that cannot be used (the CLI turns it into one line, exit 2)."""


@dataclass(frozen=True)
class Quantity:
    name: str
    dist: str
    mean: float = 0.0
    sigma: float = 0.0
    low: float = -math.inf
    high: float = math.inf
    value: float = 0.0
    source: str = ""

    def draw(self, rng: np.random.Generator) -> float:
        if self.dist == "fixed":
            return float(self.value)
        if self.dist == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.dist == "normal":
            return float(self.mean + self.sigma * rng.standard_normal())
        for _ in range(10000):                      # truncnormal: resample into [low, high]
            x = float(self.mean + self.sigma * rng.standard_normal())
            if self.low <= x <= self.high:
                return x
        raise DispersionError(f"{self.name}: [low, high] holds almost none of the normal")


@dataclass(frozen=True)
class NavProcess:
    """Error process on each navigated state, per RTN axis (1-sigma): bias + white noise,
    or first-order Gauss-Markov e_k = phi e_{k-1} + sqrt(1 - phi^2) sigma w_k, phi = exp(-dt/tau)
    (started from the initial error, so the initial error decays with tau)."""
    model: str
    tau_s: float
    position_sigma_m: tuple
    velocity_sigma_mps: tuple
    source: str = ""


@dataclass(frozen=True)
class DispersionSpec:
    quantities: dict          # name -> Quantity
    nav_process: NavProcess
    corridor: dict            # name -> [low, high]
    corridor_source: str
    text: str                 # the YAML as read (recorded by the campaign)

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]


def _num(where, value):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DispersionError(f"{where} must be a number, got {value!r}") from None
    if math.isnan(x):
        raise DispersionError(f"{where} must be a number, got NaN")
    return x


def _quantity(name, entry) -> Quantity:
    if not isinstance(entry, dict):
        raise DispersionError(f"{name}: expected a mapping with 'dist', got {entry!r}")
    dist = entry.get("dist")
    if dist not in DISTRIBUTIONS:
        raise DispersionError(f"{name}: dist must be one of {', '.join(DISTRIBUTIONS)}, got {dist!r}")
    if not str(entry.get("source", "")).strip():
        raise DispersionError(f"{name}: 'source' must say where the default comes from")
    need = {"normal": ("mean", "sigma"), "truncnormal": ("mean", "sigma", "low", "high"),
            "uniform": ("low", "high"), "fixed": ("value",)}[dist]
    extra = set(entry) - set(need) - {"dist", "source"}
    if extra:
        raise DispersionError(f"{name}: unknown key(s) {', '.join(sorted(extra))} for dist {dist}")
    vals = {}
    for k in need:
        if k not in entry:
            raise DispersionError(f"{name}: dist {dist} needs '{k}'")
        vals[k] = _num(f"{name}.{k}", entry[k])
        if not math.isfinite(vals[k]):
            raise DispersionError(f"{name}.{k} must be finite, got {vals[k]}")
    if "sigma" in vals and vals["sigma"] < 0:
        raise DispersionError(f"{name}.sigma must be >= 0, got {vals['sigma']}")
    if "low" in vals and not vals["low"] <= vals["high"]:
        raise DispersionError(f"{name}: low must be <= high, got {vals['low']} > {vals['high']}")
    return Quantity(name, dist, source=str(entry["source"]), **vals)


def _triple(where, value):
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise DispersionError(f"{where} must be [radial, along, cross], got {value!r}")
    out = tuple(_num(f"{where}[{i}]", v) for i, v in enumerate(value))
    if any(not math.isfinite(x) or x < 0 for x in out):
        raise DispersionError(f"{where} must be finite and >= 0, got {list(out)}")
    return out


def parse_spec(text: str, where: str = "dispersions") -> DispersionSpec:
    """A DispersionSpec from YAML text (raises DispersionError with a one-line reason)."""
    import yaml
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "parse error"
        raise DispersionError(f"{where}: not valid YAML ({first})") from None
    if not isinstance(doc, dict):
        raise DispersionError(f"{where}: expected a mapping at the top level")
    unknown = set(doc) - {"quantities", "navigation_process", "corridor"}
    if unknown:
        raise DispersionError(f"{where}: unknown section(s) {', '.join(sorted(unknown))}")
    qs = doc.get("quantities")
    if not isinstance(qs, dict):
        raise DispersionError(f"{where}: 'quantities' must be a mapping of name -> distribution")
    missing = [q for q in QUANTITIES if q not in qs]
    if missing:
        raise DispersionError(f"{where}: missing quantit{'y' if len(missing) == 1 else 'ies'} "
                              f"{', '.join(missing)}")
    extra = [q for q in qs if q not in QUANTITIES]
    if extra:
        raise DispersionError(f"{where}: unknown quantit{'y' if len(extra) == 1 else 'ies'} "
                              f"{', '.join(extra)}")
    quantities = {name: _quantity(name, qs[name]) for name in QUANTITIES}
    for name in ("engine.thrust_scale", "engine.mass_flow_scale"):
        q = quantities[name]
        if q.dist == "normal" and q.mean - 6 * q.sigma <= 0:
            raise DispersionError(f"{name}: a normal with this mean and sigma can go <= 0; "
                                  "use truncnormal")
    np_ = doc.get("navigation_process")
    if not isinstance(np_, dict):
        raise DispersionError(f"{where}: 'navigation_process' must be a mapping")
    model = np_.get("model")
    if model not in NAV_MODELS:
        raise DispersionError(f"navigation_process.model must be one of {', '.join(NAV_MODELS)}, "
                              f"got {model!r}")
    tau = _num("navigation_process.tau_s", np_.get("tau_s", math.inf))
    if model == "gauss_markov" and not (math.isfinite(tau) and tau > 0):
        raise DispersionError(f"navigation_process.tau_s must be a finite number > 0, got {tau}")
    if not str(np_.get("source", "")).strip():
        raise DispersionError("navigation_process: 'source' must say where the default comes from")
    proc = NavProcess(model, tau,
                      _triple("navigation_process.position_sigma_m", np_.get("position_sigma_m")),
                      _triple("navigation_process.velocity_sigma_mps", np_.get("velocity_sigma_mps")),
                      str(np_["source"]))
    cor = doc.get("corridor")
    if not isinstance(cor, dict) or not str(cor.get("source", "")).strip():
        raise DispersionError(f"{where}: 'corridor' must be a mapping with a 'source'")
    corridor = {}
    for k in CORRIDOR_KEYS:
        lim = cor.get(k)
        if not isinstance(lim, (list, tuple)) or len(lim) != 2:
            raise DispersionError(f"corridor.{k} must be [low, high], got {lim!r}")
        lo, hi = _num(f"corridor.{k}[0]", lim[0]), _num(f"corridor.{k}[1]", lim[1])
        if not lo <= hi:
            raise DispersionError(f"corridor.{k}: low must be <= high")
        corridor[k] = [lo, hi]
    return DispersionSpec(quantities, proc, corridor, str(cor["source"]), text)


def load_spec(path) -> DispersionSpec:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise DispersionError(f"cannot read dispersions file {p}: {exc.strerror or exc}") from None
    return parse_spec(text, str(p))


def default_spec_path() -> Path:
    """config/dispersions.yaml of the package's share directory (deorbit_guidance.share: the
    ament index, else the source tree, else sys.prefix)."""
    return share_path("config", "dispersions.yaml")


def run_seed(campaign_seed: int, run_id: int) -> int:
    """The seed of run `run_id`: SeedSequence(campaign_seed, spawn_key=(run_id,)), 64 bits."""
    ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(int(run_id),))
    return int(ss.generate_state(1, np.uint64)[0])


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator of one named quantity (or process) of a run."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(zlib.crc32(name.encode()),)))


def draw(spec: DispersionSpec, seed: int) -> dict:
    """{quantity name: value} of the run with this seed (SI units / degrees as named)."""
    return {name: q.draw(stream(seed, name)) for name, q in spec.quantities.items()}


def draws_json(draws: dict) -> str:
    return json.dumps({k: float(v) for k, v in draws.items()}, sort_keys=True)
