"""Stern's optimal impulsive deorbit point on an elliptic orbit, EI altitude and flight-path
angle fixed, EI speed free (thesis eqs. 2.30-2.39 = 5.1-5.10), fixed (5.11) or related to the
angle (Green & Stern, `EIRelation`); see impulsive.py for the method."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Callable, Optional

import numpy as np
from scipy.optimize import minimize_scalar

from ..constants import (
    EI_ALTITUDE_M,
    MU_WGS84_M3PS2,
    R_REF_M,
    SHUTTLE_TARGETING,
    TargetingFunctions,
)
from .transfer import (
    GRAZE_TOL,
    TWO_PI,
    check_ei,
    check_env,
    check_finite,
    check_fpa,
    time_between_true_anomalies,
    time_to_descending_radius,
    transfer_orbit,
)


@dataclass(frozen=True)
class EIRelation:
    """EI speed and flight-path angle as functions of one parameter s in [s_lo, s_hi].

    `func(s)` returns (speed m/s, fpa deg).  Build with `speed_of_fpa` (V = f(γ), s = γ in
    deg), `fpa_of_speed` (γ = g(V), s = V in m/s; Green & Stern's cos γ = Γ(V)) or `shuttle`
    (the Shuttle targeting line V*(γ*) over its unsaturated range, thesis 3.100-3.104).
    """
    name: str
    s_lo: float
    s_hi: float
    func: Callable[[float], tuple] = field(repr=False, compare=False)
    s_unit: str = ""

    def at(self, s):
        v, g = self.func(float(s))
        v = float(v)
        g = float(g)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"EI relation {self.name!r} gives speed {v} at s = {s}; must be > 0")
        if not -90.0 < g < 0.0:
            raise ValueError(f"EI relation {self.name!r} gives flight-path angle {g} deg at s = {s}; "
                             "must be in (-90, 0)")
        return v, g

    @staticmethod
    def speed_of_fpa(f, fpa_lo_deg, fpa_hi_deg, name="V(gamma)"):
        lo, hi = check_finite("fpa_lo_deg", fpa_lo_deg), check_finite("fpa_hi_deg", fpa_hi_deg)
        if not lo < hi:
            raise ValueError(f"need fpa_lo_deg < fpa_hi_deg, got {lo}, {hi}")
        check_fpa(lo), check_fpa(hi)
        return EIRelation(name, lo, hi, lambda s: (f(s), s), "deg")

    @staticmethod
    def fpa_of_speed(g, speed_lo_mps, speed_hi_mps, name="gamma(V)"):
        lo, hi = check_finite("speed_lo_mps", speed_lo_mps), check_finite("speed_hi_mps", speed_hi_mps)
        if not 0 < lo < hi:
            raise ValueError(f"need 0 < speed_lo_mps < speed_hi_mps, got {lo}, {hi}")
        return EIRelation(name, lo, hi, lambda s: (s, g(s)), "m/s")

    @staticmethod
    def shuttle(targeting: TargetingFunctions = SHUTTLE_TARGETING):
        g_lo = math.degrees(targeting.evaluate(targeting.theta_lo_rad)[0])
        g_hi = math.degrees(targeting.evaluate(targeting.theta_hi_rad)[0])
        lo, hi = min(g_lo, g_hi), max(g_lo, g_hi)
        return EIRelation.speed_of_fpa(targeting.speed_for_fpa_mps, lo, hi, name="shuttle")


@dataclass(frozen=True)
class EllipticImpulse:
    exists: bool
    reason: str
    mode: str                          # 'free' | 'fixed' | 'relation'
    perigee_altitude_m: float
    eccentricity: float
    ei_altitude_m: float
    mu: float
    r_ref_m: float
    nu_deg: float = math.nan            # burn true anomaly on the initial orbit, [0, 360)
    mirror_nu_deg: float = math.nan     # 360 - nu: same ΔV (Stern's symmetry), longer/shorter flight
    delta_v_mps: float = math.nan
    impulse_radial_mps: float = math.nan
    impulse_along_mps: float = math.nan
    delta_deg: float = math.nan                     # impulse elevation above local horizontal
    thrust_angle_from_velocity_deg: float = math.nan   # 180 = pure retro
    burn_altitude_m: float = math.nan
    pre_burn_speed_mps: float = math.nan
    pre_burn_fpa_deg: float = math.nan
    post_burn_speed_mps: float = math.nan
    post_burn_fpa_deg: float = math.nan
    ei_speed_mps: float = math.nan
    ei_fpa_deg: float = math.nan
    relation_parameter: float = math.nan
    time_to_ei_s: float = math.nan
    range_angle_deg: float = math.nan
    mirror_time_to_ei_s: float = math.nan
    transfer_apogee_altitude_m: float = math.nan
    transfer_perigee_altitude_m: float = math.nan
    apogee_burn_delta_v_mps: float = math.nan       # best impulse at apogee, for comparison
    extra: dict = field(default_factory=dict)

    def as_dict(self):
        return asdict(self)


def _pre_burn(nu, p, e, mu):
    r1 = p / (1.0 + e * np.cos(nu))
    xi = np.sqrt(mu * p) / r1                       # transverse speed   (2.41)
    eta = np.sqrt(mu / p) * e * np.sin(nu)          # radial speed       (2.42)
    return r1, xi, eta


def _dv_fixed(r1, xi, eta, r2, v2, g2, mu):
    """Impulse to reach r2 with speed v2 and fpa g2 (rad): (ΔV, ζ, w); ΔV nan if r1 is above
    the transfer apogee.  ζ takes the sign of η (η = 0: ζ <= 0, direct descent)."""
    lam = r2 * np.cos(g2) / r1
    w = lam * v2                                            # (2.35)
    z2 = 2.0 * mu * (1.0 / r1 - 1.0 / r2) + v2 * v2 * (1.0 - lam * lam)   # ζ² from (5.11)
    ok = z2 >= -GRAZE_TOL * v2 * v2
    z = np.sqrt(np.maximum(z2, 0.0))
    zeta = np.where(eta > 0, z, -z)
    dv = np.where(ok, np.hypot(zeta - eta, w - xi), np.nan)
    return dv, zeta, w


def _free_dv2(zeta, r1, xi, eta, r2, g2, mu):
    """ΔV² (2.39) as a function of ζ for free EI speed; inf where the transfer is open and
    outbound (never reaches EI)."""
    lam = r2 * math.cos(g2) / r1
    alpha = 2.0 * mu * (1.0 / r1 - 1.0 / r2)
    v2 = np.sqrt((zeta * zeta - alpha) / (1.0 - lam * lam))      # (2.37)
    w = lam * v2
    dv2 = (zeta - eta) ** 2 + (w - xi) ** 2
    energy = 0.5 * (zeta * zeta + w * w) - mu / r1
    return np.where((energy >= 0) & (zeta > 0), np.inf, dv2)


def stern_quartic_min_dv(perigee_altitude_m, eccentricity, nu_deg, ei_fpa_deg=-1.0,
                         ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2, r_ref_m=R_REF_M):
    """Cross-check: free-EI-speed impulse at ν from the real roots of Stern's quartic (2.40)
    evaluated in (2.39).  Returns (ΔV m/s, ζ m/s, real roots)."""
    p, e, r2, mu, r_ref_m = _orbit_args(perigee_altitude_m, eccentricity, ei_altitude_m, mu, r_ref_m)
    g2 = math.radians(check_fpa(ei_fpa_deg))
    nu = math.radians(check_finite("nu_deg", nu_deg))
    r1, xi, eta = (float(x) for x in _pre_burn(nu, p, e, mu))
    lam = r2 * math.cos(g2) / r1
    alpha = 2.0 * mu * (1.0 / r1 - 1.0 / r2)
    k = 1.0 - lam * lam
    coef = [1.0, -2.0 * eta * k, -alpha + eta * eta * k * k - xi * xi * lam * lam * k,
            2.0 * alpha * eta * k, -alpha * eta * eta * k * k]
    roots = np.roots(coef)
    real = sorted(float(z.real) for z in roots if abs(z.imag) <= 1e-6 * max(1.0, abs(z)))
    if not real:
        return math.nan, math.nan, real
    vals = [float(_free_dv2(np.array(z), r1, xi, eta, r2, g2, mu)) for z in real]
    i = int(np.argmin(vals))
    return math.sqrt(vals[i]), real[i], real


def _orbit_args(perigee_altitude_m, eccentricity, ei_altitude_m, mu, r_ref_m):
    hp = check_finite("perigee altitude", perigee_altitude_m)
    e = check_finite("eccentricity", eccentricity)
    he = check_finite("EI altitude", ei_altitude_m)
    mu, r_ref_m = check_env(mu, r_ref_m)
    if hp < 0:
        raise ValueError(f"perigee altitude must be >= 0 m, got {hp}")
    if he < 0:
        raise ValueError(f"EI altitude must be >= 0 m, got {he}")
    if not 0.0 <= e < 1.0:
        raise ValueError(f"eccentricity must be in [0, 1), got {e}")
    if hp <= he:
        raise ValueError(f"perigee altitude {hp / 1e3:g} km must be above the EI altitude {he / 1e3:g} km "
                         "(the orbit would reach EI without a burn)")
    rp = r_ref_m + hp
    return rp * (1.0 + e), e, r_ref_m + he, mu, r_ref_m


class _Problem:
    """Inner problem at a burn true anomaly ν: min ΔV over the free EI quantity."""

    def __init__(self, mode, p, e, r2, mu, g2=None, v2=None, relation=None, n_inner=201):
        self.mode, self.p, self.e, self.r2, self.mu = mode, p, e, r2, mu
        self.g2, self.v2, self.relation, self.n_inner = g2, v2, relation, n_inner
        if mode == "relation":
            s = np.linspace(relation.s_lo, relation.s_hi, n_inner)
            vg = [relation.at(x) for x in s]
            self.s_grid = s
            self.v_grid = np.array([x[0] for x in vg])
            self.g_grid = np.radians([x[1] for x in vg])

    # -- ν feasibility: r1(ν) <= max transfer apogee
    def nu_max(self):
        if self.mode == "free":
            return math.pi
        if self.mode == "fixed":
            ra = _apogee_radius(self.v2, self.g2, self.r2, self.mu)
        else:
            ras = [_apogee_radius(v, g, self.r2, self.mu) for v, g in zip(self.v_grid, self.g_grid, strict=True)]
            k = int(np.argmax(ras))
            ra = ras[k]
            lo = self.s_grid[max(k - 1, 0)]
            hi = self.s_grid[min(k + 1, len(self.s_grid) - 1)]
            if hi > lo:
                res = minimize_scalar(lambda s: -_apogee_radius(*self._vg(s), self.r2, self.mu),
                                      bounds=(lo, hi), method="bounded", options={"xatol": 1e-12 * max(1, abs(hi))})
                ra = max(ra, -res.fun)
            self.ra_max = ra
        rp = self.p / (1.0 + self.e)
        if not math.isfinite(ra):
            return math.pi
        if ra < rp * (1.0 - GRAZE_TOL):
            return None
        if self.e == 0.0:
            return math.pi
        c = (self.p / ra - 1.0) / self.e
        if c <= -1.0:
            return math.pi
        return math.acos(min(1.0, c))

    def _vg(self, s):
        v, g = self.relation.at(s)
        return v, math.radians(g)

    # -- vectorised ΔV_min over an array of ν (grid phase)
    def dv_grid(self, nu):
        r1, xi, eta = _pre_burn(nu, self.p, self.e, self.mu)
        if self.mode == "fixed":
            return _dv_fixed(r1, xi, eta, self.r2, self.v2, self.g2, self.mu)[0]
        if self.mode == "relation":
            dv = _dv_fixed(r1[:, None], xi[:, None], eta[:, None], self.r2,
                           self.v_grid[None, :], self.g_grid[None, :], self.mu)[0]
            dv = np.where(np.isnan(dv), np.inf, dv)
            out = dv.min(axis=1)
            return np.where(np.isfinite(out), out, np.nan)
        # free: bracket ζ in [η - D, η + D] with D = ΔV at ζ = η
        d0 = np.sqrt(_free_dv2(eta, r1, xi, eta, self.r2, self.g2, self.mu))
        t = np.linspace(-1.0, 1.0, self.n_inner)
        z = eta[:, None] + d0[:, None] * t[None, :]
        f = _free_dv2(z, r1[:, None], xi[:, None], eta[:, None], self.r2, self.g2, self.mu)
        return np.sqrt(f.min(axis=1))

    # -- scalar refined inner solve at one ν: (ΔV, ζ, w, v2, g2, s)
    def solve_at(self, nu):
        r1, xi, eta = (float(x) for x in _pre_burn(nu, self.p, self.e, self.mu))
        if self.mode == "fixed":
            dv, z, w = (float(x) for x in _dv_fixed(r1, xi, eta, self.r2, self.v2, self.g2, self.mu))
            return dv, z, w, self.v2, self.g2, math.nan
        if self.mode == "relation":
            dv = _dv_fixed(r1, xi, eta, self.r2, self.v_grid, self.g_grid, self.mu)[0]
            if np.all(np.isnan(dv)):
                return (math.nan,) * 6
            k = int(np.nanargmin(dv))
            best = (float(dv[k]), float(self.s_grid[k]))
            lo = self.s_grid[max(k - 1, 0)]
            hi = self.s_grid[min(k + 1, len(self.s_grid) - 1)]
            big = 10.0 * best[0] + 1.0

            def f(s):
                v2, g2 = self._vg(s)
                d = float(_dv_fixed(r1, xi, eta, self.r2, v2, g2, self.mu)[0])
                return d if math.isfinite(d) else big
            if hi > lo:
                res = minimize_scalar(f, bounds=(lo, hi), method="bounded",
                                      options={"xatol": 1e-10 * max(1.0, abs(hi - lo))})
                if res.fun < best[0]:
                    best = (float(res.fun), float(res.x))
            s = best[1]
            v2, g2 = self._vg(s)
            dv, z, w = (float(x) for x in _dv_fixed(r1, xi, eta, self.r2, v2, g2, self.mu))
            return dv, z, w, v2, g2, s
        # free
        d0 = math.sqrt(float(_free_dv2(np.array(eta), r1, xi, eta, self.r2, self.g2, self.mu)))
        t = np.linspace(-1.0, 1.0, self.n_inner)
        zg = eta + d0 * t
        fg = _free_dv2(zg, r1, xi, eta, self.r2, self.g2, self.mu)
        k = int(np.argmin(fg))
        lo, hi = zg[max(k - 1, 0)], zg[min(k + 1, len(zg) - 1)]
        best_z, best_f = float(zg[k]), float(fg[k])
        res = minimize_scalar(lambda z: float(_free_dv2(np.array(z), r1, xi, eta, self.r2, self.g2, self.mu)),
                              bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12 * max(1.0, d0)})
        if res.fun < best_f:
            best_z, best_f = float(res.x), float(res.fun)
        if abs(eta) <= 1e-12 * xi and best_z > 0:
            best_z = -best_z                     # symmetric in ζ at η = 0: take the direct descent
        lam = self.r2 * math.cos(self.g2) / r1
        alpha = 2.0 * self.mu * (1.0 / r1 - 1.0 / self.r2)
        v2 = math.sqrt((best_z * best_z - alpha) / (1.0 - lam * lam))
        return math.sqrt(best_f), best_z, lam * v2, v2, self.g2, math.nan


def _apogee_radius(v2, g2, r2, mu):
    H = r2 * v2 * math.cos(g2)
    p = H * H / mu
    energy = 0.5 * v2 * v2 - mu / r2
    if energy >= 0:
        return math.inf
    a = -mu / (2.0 * energy)
    return a * (1.0 + math.sqrt(max(0.0, 1.0 - p / a)))


def optimal_impulse_elliptic(perigee_altitude_m, eccentricity, ei_fpa_deg=-1.0,
                             ei_speed_mps=None, relation: Optional[EIRelation] = None,
                             ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2, r_ref_m=R_REF_M,
                             n_grid=721, n_inner=201, start_nu_deg=None) -> EllipticImpulse:
    """Minimum single impulse from an orbit (perigee altitude, e) to EI at `ei_altitude_m`.

    Mode by arguments: `relation` given -> EI speed and fpa tied by the relation (ei_fpa_deg
    and ei_speed_mps ignored; must be None / default); else `ei_speed_mps` given -> fixed EI
    speed and fpa (constraint 5.11); else free EI speed with fixed fpa (Stern).
    `start_nu_deg` (optional) adds `extra['coast_from_start_s']`, the forward coast time from
    that true anomaly to the primary burn point.  For e = 0 the burn point is arbitrary
    (reported as ν = 0).  `exists` is False when no burn point reaches EI (fixed speed:
    perigee above the transfer-orbit apogee; relation: above every apogee of the relation).
    `apogee_burn_delta_v_mps` is the best impulse at apogee (nan if apogee cannot reach EI).
    """
    p, e, r2, mu, r_ref_m = _orbit_args(perigee_altitude_m, eccentricity, ei_altitude_m, mu, r_ref_m)
    n_grid = int(n_grid)
    n_inner = int(n_inner)
    if n_grid < 16 or n_inner < 16:
        raise ValueError("n_grid and n_inner must be >= 16")
    if relation is not None:
        if ei_speed_mps is not None:
            raise ValueError("give either ei_speed_mps or relation, not both")
        mode = "relation"
        prob = _Problem(mode, p, e, r2, mu, relation=relation, n_inner=n_inner)
    elif ei_speed_mps is not None:
        mode = "fixed"
        v, g, _ = check_ei(ei_speed_mps, ei_fpa_deg, r2 - r_ref_m)
        prob = _Problem(mode, p, e, r2, mu, g2=math.radians(g), v2=v)
    else:
        mode = "free"
        g = check_fpa(ei_fpa_deg)
        prob = _Problem(mode, p, e, r2, mu, g2=math.radians(g), n_inner=n_inner)
    hp = p / (1.0 + e) - r_ref_m
    base = dict(mode=mode, perigee_altitude_m=hp, eccentricity=e, ei_altitude_m=r2 - r_ref_m,
                mu=mu, r_ref_m=r_ref_m)

    numax = prob.nu_max()
    if numax is None:
        if mode == "fixed":
            ra = _apogee_radius(prob.v2, prob.g2, r2, mu) - r_ref_m
            why = (f"perigee altitude {hp / 1e3:g} km is above the transfer-orbit apogee "
                   f"{ra / 1e3:.3f} km: no impulsive solution")
            base.update(ei_speed_mps=prob.v2, ei_fpa_deg=math.degrees(prob.g2))
        else:
            ra = prob.ra_max - r_ref_m
            why = (f"perigee altitude {hp / 1e3:g} km is above every transfer-orbit apogee of the "
                   f"relation (max {ra / 1e3:.3f} km): no impulsive solution")
        return EllipticImpulse(False, why, **base, transfer_apogee_altitude_m=ra)

    nus = np.linspace(0.0, numax, n_grid)
    dvs = prob.dv_grid(nus)
    dvs = np.where(np.isnan(dvs), np.inf, dvs)
    k = int(np.argmin(dvs))
    cands = [(float(dvs[k]), float(nus[k]))]
    lo, hi = nus[max(k - 1, 0)], nus[min(k + 1, n_grid - 1)]
    if hi > lo:
        big = 10.0 * cands[0][0] + 1.0

        def fnu(x):
            d = prob.solve_at(x)[0]
            return d if math.isfinite(d) else big
        res = minimize_scalar(fnu, bounds=(lo, hi), method="bounded", options={"xatol": 1e-11})
        cands.append((float(res.fun), float(res.x)))
    for x in (0.0, numax):
        d = prob.solve_at(x)[0]
        if math.isfinite(d):
            cands.append((d, x))
    nu_best = min(cands)[1]

    sols = []
    for nu in {nu_best, (TWO_PI - nu_best) % TWO_PI}:
        dv, z, w, v2, g2, s = prob.solve_at(nu)
        if not math.isfinite(dv):
            continue
        r1, xi, eta = (float(x) for x in _pre_burn(nu, p, e, mu))
        tof, rng = time_to_descending_radius(r1, z, w, r2, mu)
        sols.append(dict(nu=nu, dv=dv, z=z, w=w, v2=v2, g2=g2, s=s, r1=r1, xi=xi, eta=eta,
                         tof=tof, rng=rng))
    if not sols:
        return EllipticImpulse(False, "no feasible burn point found", **base)
    sols.sort(key=lambda d: (d["tof"] if math.isfinite(d["tof"]) else math.inf))
    S = sols[0]
    M = sols[1] if len(sols) > 1 else sols[0]
    T = transfer_orbit(S["v2"], math.degrees(S["g2"]), r2 - r_ref_m, mu, r_ref_m)
    dr, da = S["z"] - S["eta"], S["w"] - S["xi"]
    v1 = math.hypot(S["xi"], S["eta"])
    cosang = (dr * S["eta"] + da * S["xi"]) / (S["dv"] * v1) if S["dv"] > 0 else 1.0
    apo = prob.solve_at(math.pi) if e > 0 else (S["dv"],)
    extra = {}
    if start_nu_deg is not None and e > 0:
        extra["start_nu_deg"] = float(start_nu_deg)
        extra["coast_from_start_s"] = time_between_true_anomalies(
            math.radians(float(start_nu_deg)), S["nu"], p, e, mu)
    return EllipticImpulse(
        True, "", **base,
        nu_deg=math.degrees(S["nu"]) % 360.0, mirror_nu_deg=math.degrees(M["nu"]) % 360.0,
        delta_v_mps=S["dv"], impulse_radial_mps=dr, impulse_along_mps=da,
        delta_deg=math.degrees(math.asin(max(-1.0, min(1.0, dr / S["dv"])))) if S["dv"] > 0 else 0.0,
        thrust_angle_from_velocity_deg=math.degrees(math.acos(max(-1.0, min(1.0, cosang)))),
        burn_altitude_m=S["r1"] - r_ref_m, pre_burn_speed_mps=v1,
        pre_burn_fpa_deg=math.degrees(math.atan2(S["eta"], S["xi"])),
        post_burn_speed_mps=math.hypot(S["z"], S["w"]),
        post_burn_fpa_deg=math.degrees(math.atan2(S["z"], S["w"])),
        ei_speed_mps=S["v2"], ei_fpa_deg=math.degrees(S["g2"]), relation_parameter=S["s"],
        time_to_ei_s=S["tof"], range_angle_deg=math.degrees(S["rng"]),
        mirror_time_to_ei_s=M["tof"],
        transfer_apogee_altitude_m=T.apogee_altitude_m, transfer_perigee_altitude_m=T.perigee_altitude_m,
        apogee_burn_delta_v_mps=apo[0] if math.isfinite(apo[0]) else math.nan, extra=extra)


def optimal_impulse_for_case(case, ei_fpa_deg=-1.0, ei_speed_mps=None, relation=None,
                             ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2, **kw) -> EllipticImpulse:
    """`optimal_impulse_elliptic` for a catalogue case (deorbit_guidance.cases.Case); the
    case's initial true anomaly is used for `extra['coast_from_start_s']`.  Uses the case
    catalogue's reference radius (R_REF_M)."""
    return optimal_impulse_elliptic(case.perigee_altitude_m, case.eccentricity, ei_fpa_deg=ei_fpa_deg,
                                    ei_speed_mps=ei_speed_mps, relation=relation,
                                    ei_altitude_m=ei_altitude_m, mu=mu, r_ref_m=R_REF_M,
                                    start_nu_deg=case.true_anomaly_deg, **kw)
