"""Shuttle-style deorbit targeting (Tempelman 1973, GN&C Equation Document No. 14 Rev. 1).

Section 1 (`find_opportunity`): landing-time and crossrange selection. The state is updated
to the projected landing-site time t_PLS, the site (rotating with the Earth) is evaluated at
the landing time t_PLS + Δt_E, projected into the orbit plane (i_LSP), and t_PLS is corrected
by the conic time Δt_IP through θ_IP ∈ [-30°, 330°) (Sec. 4.1; twice on the first pass, once on
later ones). An unacceptable crossrange moves t_PLS one period later; past the latest
landing time the acceptable crossrange is widened by Δd_ACR and the search restarts.

Section 2 (`target_burn`): the burn-timing iteration. The EI target vector lies in the
orbit plane θ_E up-track of the in-plane site projection at the landing time, at the EI
radius. For each trial ignition time t_D the state is coasted to t_D, ω_F is estimated from
eqs. (4.1)-(4.5), the PEG-4 predictor (predictor.py) gives the finite burn that reaches the EI
target on the target line, and α_MID (the thrust angle at the burn centroid from the local
horizontal) is evaluated. A secant (Newton-Raphson, as ITER) on t_D drives α_MID to zero:
phase 1 with the landing time held, phase 2 (|α_MID| < ε2) with the landing time re-derived
from the predicted EI time (t_land = t_EI + t_entry) on every cycle (Sec. 2).

Sign of Δt_E (Tempelman's text evaluates the site at t_PLS - Δt_E; baseline erratum 2): here
t_PLS is when the *orbit* passes over the site projection and the landing is Δt_E later.
Guidance gravity 'kepler': every update is conic. 'j2': in phase 2 (and in flight) the coast from
burnout to EI is flown with J2 and the conic aim point and line are offset (predict_burn_j2); the
coasts to the ignition point stay conic (the re-targeting from the actual state before ignition
and the closed-loop burn absorb their error).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigError, GuidanceConfig
from ..kepler import coast_si, orbital_period_s
from ..site import site_unit_vector
from .conic import angle_about, in_plane, line_velocity, time_through_angle, unit
from .predictor import BurnPrediction, predict_burn, predict_burn_j2, thrust_displacement
from .steering import TURNING_CHOICES, thrust_angle, turning_rate

NMI_M = 1852.0


@dataclass(frozen=True)
class ShuttleSettings:
    """Constants of the Shuttle-style mode that Tempelman leaves to the mission (SI).

    entry_range_rad: θ_E, central angle EI -> landing site (None: targets.range_angle_rad).
    entry_time_s: EI -> landing time (Tempelman Sec. 6: "not yet available"; ≈ 1,900 s).
    time_bias_s: Δt_E (None: entry_time_s - θ_E/ω, the entry's delay over the orbit's time).
    earliest_landing_s / landing_window_s: t_ETL - t0 and t_LTL - t_ETL.
    crossrange_increment_m: Δd_ACR (100 n.mi.); d_ACR itself is limits.crossrange_tol_m.
    turning: 'primer' (ω_F from eqs. 4.1-4.5) or 'fixed' (ω_F = 0).
    eps_rough_deg / eps_fine_deg: ε2 / ε1 on α_MID; max_step_s caps a secant step.
    min_ignition_lead_s: the ignition must be at least this far after the state.
    retarget_before_ignition_s: coast-phase re-targeting times (s before ignition).
    freeze_tgo_s: in flight, below this t_go the steering is frozen and the cutoff scheduled.
    """
    entry_range_rad: float | None = None
    entry_time_s: float = 1900.0
    time_bias_s: float | None = None
    earliest_landing_s: float = 5400.0
    landing_window_s: float = 2 * 86400.0
    crossrange_increment_m: float = 100.0 * NMI_M
    max_crossrange_m: float = 2500.0e3
    turning: str = "primer"
    eps_rough_deg: float = 1.0
    eps_fine_deg: float = 0.005
    max_iter: int = 40
    max_step_s: float = 200.0
    min_ignition_lead_s: float = 30.0
    retarget_before_ignition_s: tuple = (3000.0, 600.0)
    freeze_tgo_s: float = 4.0

    def __post_init__(self):
        if self.turning not in TURNING_CHOICES:
            raise ConfigError(f"shuttle turning must be one of {', '.join(TURNING_CHOICES)}, got {self.turning!r}")
        for name in ("entry_time_s", "earliest_landing_s", "landing_window_s", "crossrange_increment_m",
                     "eps_rough_deg", "eps_fine_deg", "max_step_s", "freeze_tgo_s"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ConfigError(f"shuttle {name} must be a positive finite number, got {val!r}")
        if self.entry_range_rad is not None and not (0.0 < self.entry_range_rad < math.pi):
            raise ConfigError(f"shuttle entry_range_rad must be in (0, π), got {self.entry_range_rad!r}")


class TargetingError(RuntimeError):
    """No Shuttle-style solution (message says why)."""


@dataclass
class Opportunity:
    """Section 1 output: the deorbit opportunity (ECI, SI)."""
    t_pls_s: float            # orbit over the in-plane projection of the site
    t_land_s: float           # = t_PLS + Δt_E
    site_unit: np.ndarray     # site at t_land
    i_h: np.ndarray
    crossrange_m: float       # signed: + = site on the i_h side (left of track)
    revolutions: int          # periods added to the first estimate
    d_acr_m: float            # acceptable crossrange that was used
    time_bias_s: float


@dataclass
class ShuttleTarget:
    """Section 2 output (all times absolute, SI/ECI)."""
    converged: bool
    reason: str
    t_ig_s: float
    t_ei_s: float
    t_land_s: float
    r_ei_target_m: np.ndarray
    site_unit: np.ndarray
    omega_f: float
    alpha_mid_deg: float
    theta_t_rad: float
    prediction: BurnPrediction
    mass_kg: float
    iterations: int
    history: list = field(default_factory=list)      # (t_D, α_MID deg, phase)
    opportunity: Opportunity | None = None
    offset: tuple = (0.0, 0.0)                        # J2 offset targeting (δθ rad, δc1 m/s)

    @property
    def burn_time_s(self) -> float:
        return self.prediction.t_go_s

    def as_dict(self) -> dict:
        p = self.prediction
        return {"converged": self.converged, "reason": self.reason, "t_ig_s": self.t_ig_s,
                "t_ei_s": self.t_ei_s, "t_land_s": self.t_land_s, "burn_time_s": p.t_go_s,
                "delta_v_mps": p.delta_v_mps, "omega_f_degps": math.degrees(self.omega_f),
                "alpha_mid_deg": self.alpha_mid_deg, "transfer_angle_deg": math.degrees(self.theta_t_rad),
                "coast_after_burn_s": p.coast_s, "iterations": self.iterations,
                "crossrange_km": None if self.opportunity is None else self.opportunity.crossrange_m / 1e3,
                "history": [list(h) for h in self.history]}


# --- geometry ---------------------------------------------------------------------------------
def entry_range_rad(config: GuidanceConfig, settings: ShuttleSettings) -> float:
    return config.targets.range_angle_rad if settings.entry_range_rad is None else settings.entry_range_rad


def ei_radius_m(config: GuidanceConfig) -> float:
    return config.profile.r_ref_m + config.targets.ei_altitude_m


def ei_target(t_land_s, i_h, config: GuidanceConfig, settings: ShuttleSettings):
    """EI target vector: θ_E up-track of the in-plane site projection at t_land, EI radius
    (i_EI = i_LSP cos θ_E - (i_h × i_LSP) sin θ_E). Returns (r_EI, site unit vector)."""
    s = site_unit_vector(config.site, config.profile, t_land_s)
    i_lsp = in_plane(s, i_h)
    th = entry_range_rad(config, settings)
    i_ei = math.cos(th) * i_lsp - math.sin(th) * np.cross(i_h, i_lsp)
    return ei_radius_m(config) * i_ei, s


def crossrange_m(site_unit, i_h, config: GuidanceConfig) -> float:
    """Signed crossrange R·asin(i_LS·i_H) (+ = site on the angular-momentum side)."""
    return config.profile.r_ref_m * math.asin(max(-1.0, min(1.0, float(site_unit @ i_h))))


def _wrap_ip(theta):
    """θ_IP into [-30°, 330°) (Tempelman Sec. 4.1)."""
    lo = -math.pi / 6.0
    return (theta - lo) % (2.0 * math.pi) + lo


# --- Section 1 --------------------------------------------------------------------------------
def find_opportunity(t0_s, r0_m, v0_mps, config: GuidanceConfig, settings: ShuttleSettings,
                     after_s: float | None = None) -> Opportunity:
    """Earliest landing time at or after t_ETL (or after `after_s`, an earlier t_PLS to
    skip) whose crossrange is acceptable."""
    mu = config.profile.mu_m3ps2
    P = orbital_period_s(r0_m, v0_mps, mu)
    w = 2.0 * math.pi / P
    dte = (settings.entry_time_s - entry_range_rad(config, settings) / w
           if settings.time_bias_s is None else settings.time_bias_s)
    t_etl = t0_s + settings.earliest_landing_s
    t_ltl = t_etl + settings.landing_window_s
    d_acr = config.limits.crossrange_tol_m

    def update(t):
        r, v = coast_si(r0_m, v0_mps, t - t0_s, mu)
        return r, v, unit(np.cross(r, v))

    def start():
        t = t_etl - dte + P / 12.0
        if after_s is not None:
            t = max(t, after_s + P)
        return t

    t_pls, first, revs = start(), True, 0
    for _ in range(2000):
        r, v, i_h = update(t_pls)
        for k in range(2 if first else 1):
            if k == 1:
                r, v, i_h = update(t_pls)
            s = site_unit_vector(config.site, config.profile, t_pls + dte)
            th_ip = _wrap_ip(angle_about(r, in_plane(s, i_h), i_h))
            t_pls += time_through_angle(r, v, th_ip, mu)
        s = site_unit_vector(config.site, config.profile, t_pls + dte)
        cr = crossrange_m(s, i_h, config)
        if abs(cr) <= d_acr:
            return Opportunity(t_pls, t_pls + dte, s, i_h, cr, revs, d_acr, dte)
        t_pls += P
        first = False
        revs += 1
        if t_pls + dte > t_ltl:
            d_acr += settings.crossrange_increment_m
            if d_acr > settings.max_crossrange_m:
                break
            t_pls, first, revs = start(), True, 0
    raise TargetingError(f"no deorbit opportunity with crossrange below {settings.max_crossrange_m / 1e3:.0f} km "
                         f"between {settings.earliest_landing_s:.0f} s and "
                         f"{settings.earliest_landing_s + settings.landing_window_s:.0f} s from the state")


# --- Section 2 --------------------------------------------------------------------------------
def alpha_mid(pred: BurnPrediction, r_d, v_d, mass_kg, config: GuidanceConfig) -> float:
    """α_MID (rad): thrust angle at the thrust centroid t_λ from the local horizontal, at
    the predicted position there (conic coast plus the thrust displacement)."""
    veh = config.vehicle
    t = min(max(pred.t_lambda_s, 0.0), pred.t_go_s)
    rc, _ = coast_si(r_d, v_d, t, config.profile.mu_m3ps2)
    dr, _ = thrust_displacement(t, mass_kg, veh.thrust_n, veh.mass_flow_kgps, pred)
    return thrust_angle(pred.direction(t), rc + dr, pred.i_h)


def _impulsive_seed(t_dir, r_dir, v_dir, r_ei, config):
    """Golden-section search of the transfer angle θ ∈ [40°, 250°] for the least impulsive
    Δv onto the target line (baseline Sec. 5.6). Returns (t_D of the impulse, Δv)."""
    mu = config.profile.mu_m3ps2
    t = config.targets

    def dv(th):
        tt = t_dir + time_through_angle(r_dir, v_dir, -th, mu)
        r, v = coast_si(r_dir, v_dir, tt - t_dir, mu)
        vd = line_velocity(r, r_ei, t.line_c1_mps, t.line_c2, mu, unit(np.cross(r, v)))
        return (float("inf") if vd is None else float(np.linalg.norm(vd - v))), tt

    a, b = math.radians(40.0), math.radians(250.0)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = dv(c)[0], dv(d)[0]
    while b - a > math.radians(0.2):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = dv(c)[0]
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = dv(d)[0]
    f, tt = dv(0.5 * (a + b))
    return tt, f


def target_burn(t0_s, r0_m, v0_mps, mass_kg, config: GuidanceConfig, settings: ShuttleSettings,
                opp: Opportunity, t_d_guess: float | None = None) -> ShuttleTarget:
    """Section 2: ignition time with α_MID = 0 for the opportunity `opp` (see module doc)."""
    mu = config.profile.mu_m3ps2
    veh, tg = config.vehicle, config.targets
    c1, c2 = tg.line_c1_mps, tg.line_c2
    i_h = unit(np.cross(r0_m, v0_mps))
    P = orbital_period_s(r0_m, v0_mps, mu)
    w = 2.0 * math.pi / P
    t_land = opp.t_land_s
    r_ei, site = ei_target(t_land, i_h, config, settings)
    if t_d_guess is None:
        # the orbit's pass over the EI direction nearest the nominal EI time, then the seed
        t_ei_nom = t_land - settings.entry_time_s
        r_n, v_n = coast_si(r0_m, v0_mps, t_ei_nom - t0_s, mu)
        t_dir = t_ei_nom + time_through_angle(r_n, v_n, angle_about(r_n, r_ei, i_h), mu)
        r_dir, v_dir = coast_si(r0_m, v0_mps, t_dir - t0_s, mu)
        t_imp, dv_imp = _impulsive_seed(t_dir, r_dir, v_dir, r_ei, config)
        if not math.isfinite(dv_imp):
            raise TargetingError("no impulsive transfer reaches the target line from this orbit")
        vex = veh.thrust_n / veh.mass_flow_kgps
        t_b = mass_kg / veh.mass_flow_kgps * (1.0 - math.exp(-dv_imp / vex))
        t_d = t_imp - 0.5 * t_b
    else:
        t_d = t_d_guess
        t_b = None
    phase, hist, prev = 1, [], None
    pred, vgo_warm, t_ei_pred = None, None, None
    offset, j2 = (0.0, 0.0), config.gravity == "j2"
    eps1, eps2 = math.radians(settings.eps_fine_deg), math.radians(settings.eps_rough_deg)
    converged, reason = False, "α_MID iteration did not converge"
    for _ in range(settings.max_iter):
        r_d, v_d = coast_si(r0_m, v0_mps, t_d - t0_s, mu)
        ih_d = unit(np.cross(r_d, v_d))
        if phase == 2 and t_ei_pred is not None:
            t_land = t_ei_pred + settings.entry_time_s
            r_ei, site = ei_target(t_land, ih_d, config, settings)
        theta_t = angle_about(r_d, r_ei, ih_d) % (2.0 * math.pi)
        if not (math.radians(10.0) < theta_t < math.radians(330.0)):
            reason = f"transfer angle {math.degrees(theta_t):.1f} deg out of range"
            break
        if t_b is None:
            vd = line_velocity(r_d, r_ei, c1, c2, mu, ih_d)
            dv = float(np.linalg.norm(vd - v_d)) if vd is not None else 100.0
            t_b = mass_kg / veh.mass_flow_kgps * (1.0 - math.exp(-dv * veh.mass_flow_kgps / veh.thrust_n))
        om_f = turning_rate(c2, theta_t - 0.5 * w * t_b, t_b, w, settings.turning)
        try:
            if j2 and phase == 2:
                pred, offset = predict_burn_j2(r_d, v_d, mass_kg, veh.thrust_n, veh.mass_flow_kgps, mu, r_ei,
                                               c1, c2, om_f, vgo0=vgo_warm, i_h=ih_d, offset=offset)
            else:
                pred = predict_burn(r_d, v_d, mass_kg, veh.thrust_n, veh.mass_flow_kgps, mu, r_ei, c1, c2, om_f,
                                    vgo0=vgo_warm, i_h=ih_d)
        except ValueError as exc:
            reason = f"powered-flight predictor failed: {exc}"
            pred = None
            break
        if not pred.converged and not (j2 and phase == 2):
            pred = predict_burn(r_d, v_d, mass_kg, veh.thrust_n, veh.mass_flow_kgps, mu, r_ei, c1, c2, om_f,
                                i_h=ih_d, max_iter=200)
        t_b = pred.t_go_s
        a = alpha_mid(pred, r_d, v_d, mass_kg, config)
        t_ei_new = t_d + pred.t_go_s + pred.coast_s
        moved = abs(t_ei_new + settings.entry_time_s - t_land) if phase == 2 else 0.0
        t_ei_pred = t_ei_new
        hist.append((t_d, math.degrees(a), phase))
        if phase == 1 and abs(a) < eps2:
            phase = 2
            continue
        if phase == 2 and abs(a) < eps1 and moved < 0.5:
            converged, reason = True, ""
            break
        # secant on t_D (ITER): dα/dt_D < 0; seed slope -1.8 ω (baseline Sec. 5.4)
        slope = -1.8 * w
        if prev is not None and prev[0] != t_d:
            s = (a - prev[1]) / (t_d - prev[0])
            if s < 0.0:
                slope = s
        step = max(-settings.max_step_s, min(settings.max_step_s, -a / slope))
        prev = (t_d, a)
        vgo_warm = pred.vgo_mps
        t_d += step
    if pred is None or t_ei_pred is None:
        raise TargetingError(reason)
    r_dd, v_dd = coast_si(r0_m, v0_mps, t_d - t0_s, mu)
    res = ShuttleTarget(converged, reason, t_d, t_ei_pred, t_land, r_ei, site, pred.omega_f,
                        math.degrees(alpha_mid(pred, r_dd, v_dd, mass_kg, config)),
                        angle_about(r_dd, r_ei, pred.i_h) % (2 * math.pi),
                        pred, mass_kg, len(hist), hist, opp, offset)
    if converged:
        res.reason = validity(res, t0_s, config, settings)
        res.converged = res.reason == ""
    return res


def validity(res: ShuttleTarget, t0_s, config: GuidanceConfig, settings: ShuttleSettings) -> str:
    """Why a converged solution cannot be flown ('' when it can)."""
    veh, lim = config.vehicle, config.limits
    p = res.prediction
    if res.t_ig_s < t0_s + settings.min_ignition_lead_s:
        return f"ignition {res.t_ig_s - t0_s:.0f} s after the state, less than {settings.min_ignition_lead_s:.0f} s"
    if not (lim.burn_time_min_s <= p.t_go_s <= lim.burn_time_max_s):
        return f"burn time {p.t_go_s:.0f} s outside [{lim.burn_time_min_s:.0f}, {lim.burn_time_max_s:.0f}] s"
    if res.mass_kg - veh.mass_flow_kgps * p.t_go_s < veh.dry_mass_kg:
        return f"needs {veh.mass_flow_kgps * p.t_go_s:.0f} kg of propellant, only {res.mass_kg - veh.dry_mass_kg:.0f} kg on board"
    if p.coast_s < 0.0:
        return "EI before burnout"
    return ""


def shuttle_target(t0_s, r0_m, v0_mps, mass_kg, config: GuidanceConfig,
                   settings: ShuttleSettings | None = None, max_opportunities: int = 6) -> ShuttleTarget:
    """Sections 1 and 2 from a state: the first opportunity whose α_MID iteration converges
    to a flyable burn (later opportunities are tried when one fails)."""
    settings = settings or ShuttleSettings()
    after, last = None, None
    for _ in range(max_opportunities):
        opp = find_opportunity(t0_s, r0_m, v0_mps, config, settings, after_s=after)
        try:
            res = target_burn(t0_s, r0_m, v0_mps, mass_kg, config, settings, opp)
        except TargetingError as exc:
            last = str(exc)
            after = opp.t_pls_s
            continue
        if res.converged:
            return res
        last = res.reason
        after = opp.t_pls_s
    raise TargetingError(f"no flyable Shuttle-style deorbit in {max_opportunities} opportunities: {last}")
