"""EI target sets 1-5 (thesis Sec. 3.3), the Shuttle target line, and their multiplier-free
transversality conditions.

Each set is k terminal constraints ψ(r_f, V_f) = 0 (k = 4 for Sets 1-2, 3 for Sets 3-5, 2 for
`line`: EI radius and v_r = c1 + c2·v_h, Tempelman 1973 Sec. 1, with Θ and crossrange free).
Transversality λ_f = G ν (G = ∇ψ, 6×k) is imposed without multipliers as (P λ_f)_idx = 0,
P = I - G (GᵀG)⁻¹ Gᵀ the projector onto range(G)⊥ and idx 6-k well-conditioned rows
chosen once per solve. This is one derivation for every set (docs/targets.md), has no
division by R_hᵀV_f, and so stays well-posed at zero crossrange, unlike (3.76)-(3.97).
Everything here is nondimensional, batched and complex-step safe.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .constants import EI_ALTITUDE_M, FT_M, R_REF_M, SHUTTLE_TARGETING, TargetingFunctions
from .target_sets import NAMES as SET_NAMES
from .target_sets import Condition, TargetSet, target_set

__all__ = ["SET_NAMES", "TargetSpec", "TerminalConditions"]
# Shuttle-like deorbit target line (DMP local fit at V_EI = 25,700 ft/s; shuttle-targeting-
# baseline.md Sec. 3): v_r = c1 + c2·v_h with c1 = 14,896 ft/s, c2 = -0.6001.
LINE_C1_MPS = 14896.0 * FT_M
LINE_C2 = -0.6001


@dataclass(frozen=True)
class TargetSpec:
    """Public (SI) description of the EI targets.

    set1: V*(Θ), γ*(Θ) and zero crossrange; set2: Θ = Θ*, f(V, γ) = 0, zero crossrange;
    set3: V*(Θ), γ*(Θ); set4: Θ = Θ*, f(V, γ) = 0; set5: fixed speed and γ.
    f(V, γ) = V - relation_slope_mps_per_deg·γ_deg - relation_offset_mps (thesis 3.104 with
    the corrected constant 25937.43 ft/s).
    line: the Shuttle target line v_r = line_c1_mps + line_c2·v_h at the EI radius (radial and
    horizontal inertial velocity, Tempelman 1973 Sec. 1); Θ and crossrange free (as set 3,
    crossrange is met by the timing), i.e. f(V, γ) = V sin γ - c1 - c2 V cos γ = 0.
    """
    name: str = "set3"
    ei_altitude_m: float = EI_ALTITUDE_M
    speed_mps: float = 7879.5
    fpa_deg: float = -1.0
    range_angle_rad: float = 1.3265
    functions: TargetingFunctions = field(default_factory=lambda: SHUTTLE_TARGETING)
    relation_slope_mps_per_deg: float = 85.5849 * FT_M
    relation_offset_mps: float = 25937.43 * FT_M
    line_c1_mps: float = LINE_C1_MPS
    line_c2: float = LINE_C2

    def __post_init__(self):
        kind = target_set(self.name).condition
        if not (0.0 < self.ei_altitude_m < 1.0e6):
            raise ValueError("ei_altitude_m must be in (0, 1000 km)")
        if kind is Condition.FIXED and not (1000.0 < self.speed_mps < 12000.0 and -30.0 < self.fpa_deg < 0.0):
            raise ValueError(f"{self.name} needs 1000 < speed_mps < 12000 and -30 < fpa_deg < 0")
        if not (math.isfinite(self.line_c1_mps) and math.isfinite(self.line_c2)
                and abs(self.line_c1_mps) < 1.0e5 and abs(self.line_c2) < 100.0):
            raise ValueError(f"target line needs finite |line_c1_mps| < 1e5 and |line_c2| < 100, got "
                             f"{self.line_c1_mps!r}, {self.line_c2!r}")
        if kind is Condition.LINE:
            g = self.line_fpa_deg(7800.0)
            if not (-30.0 < g < 0.0):
                raise ValueError(f"target line v_r = {self.line_c1_mps:g} m/s + {self.line_c2:g}·v_h gives "
                                 f"no descending EI flight-path angle in (-30, 0) deg at 7,800 m/s "
                                 f"(got {g:.3f} deg)")

    @property
    def set(self) -> TargetSet:
        """The registry entry of this set: what it constrains and can do."""
        return target_set(self.name)

    @property
    def uses_site(self) -> bool:
        return self.set.uses_site

    def line_residual_mps(self, v_r_mps: float, v_h_mps: float) -> float:
        """v_r - c1 - c2·v_h (m/s): zero on the target line."""
        return v_r_mps - self.line_c1_mps - self.line_c2 * v_h_mps

    def line_fpa_deg(self, speed_mps: float) -> float:
        """Flight-path angle (deg) on the target line at inertial speed V: the root of
        V sin γ = c1 + c2 V cos γ with |γ| < 90 deg, γ = atan c2 + asin(c1 / (V √(1 + c2²)));
        NaN when the line does not reach that speed."""
        x = self.line_c1_mps / (speed_mps * math.sqrt(1.0 + self.line_c2 ** 2))
        if abs(x) > 1.0:
            return float("nan")
        return math.degrees(math.atan(self.line_c2) + math.asin(x))

    def ideal(self, theta_rad: float):
        """(γ deg, V m/s) the set asks for at range angle Θ (for reports)."""
        kind = self.set.condition
        if kind is Condition.FUNCTIONS:
            g, _, v, _ = self.functions.evaluate(theta_rad)
            return math.degrees(g), v
        if kind is Condition.FIXED:
            return self.fpa_deg, self.speed_mps
        return None, None

    def ei_errors(self, fpa_deg: float, speed_mps: float, range_angle_rad: float = float("nan"),
                  v_r_mps: float | None = None, v_h_mps: float | None = None):
        """(flight-path angle error deg, speed-type error m/s) of an achieved EI against what
        the set asks for there; None where the set does not define one.

        set1/set3: γ*(Θ), V*(Θ) at the achieved range angle Θ; set5: the fixed γ and V;
        set2/set4: the relation f(V, γ) = V - a·γ - b, as the speed error f and the angle
        error γ - (V - b)/a; line: γ - line_fpa_deg(V) and the radial-velocity residual
        v_r - c1 - c2·v_h (given v_r, v_h; else computed from V and γ)."""
        g, v = float(fpa_deg), float(speed_mps)
        kind = self.set.condition
        if kind is Condition.FUNCTIONS:
            if not math.isfinite(range_angle_rad):
                return None, None
            g_i, v_i = self.ideal(range_angle_rad)
            return g - g_i, v - v_i
        if kind is Condition.FIXED:
            return g - self.fpa_deg, v - self.speed_mps
        if kind is Condition.RELATION:
            a, b = self.relation_slope_mps_per_deg, self.relation_offset_mps
            return g - (v - b) / a, v - a * g - b
        if v_r_mps is None or v_h_mps is None:
            v_r_mps, v_h_mps = v * math.sin(math.radians(g)), v * math.cos(math.radians(g))
        g_line = self.line_fpa_deg(v)
        return (g - g_line if math.isfinite(g_line) else None), self.line_residual_mps(v_r_mps, v_h_mps)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _cross(a, b):
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _rtn(r, v):
    """Radial, along-track, orbit-normal unit vectors of (r, v) (batched)."""
    er = r / np.sqrt(_dot(r, r))[..., None]
    h = _cross(r, v)
    en = h / np.sqrt(_dot(h, h))[..., None]
    return er, _cross(en, er), en


def _rotate_vec(x, a1, a2, t1, t2):
    """Rotate x by the rotation vector t1·a1 + t2·a2 (a1 ⊥ a2 unit vectors; Rodrigues)."""
    w = t1 * a1 + t2 * a2
    th = math.hypot(t1, t2)
    if th == 0:
        return x
    k = w / th
    kx = _cross(k, x)
    return x * math.cos(th) + kx * math.sin(th) + k * _dot(k, x)[..., None] * (1 - math.cos(th))


class TerminalConditions:
    """Nondimensional terminal constraints, gradients and transversality for one spec."""

    def __init__(self, spec: TargetSpec, velocity_unit_mps: float, u_hac=None, length_unit_m=R_REF_M):
        self.spec = spec
        self.k = spec.set.n_constraints
        self.r_ei = (length_unit_m + spec.ei_altitude_m) / length_unit_m
        self.vu = velocity_unit_mps
        if spec.uses_site and u_hac is None:
            raise ValueError(f"{spec.name} needs the targeted landing-site unit vector")
        if u_hac is not None:        # (kept for every set: the EI range window can pin Θ)
            u = np.asarray(u_hac, float)
            self.u = u / np.linalg.norm(u)
        else:
            self.u = None
        tf = spec.functions
        self._g = (math.radians(tf.gamma_slope_deg_per_rad), math.radians(tf.gamma_offset_deg))
        self._v = (tf.speed_slope_ftps_per_rad * FT_M / velocity_unit_mps,
                   tf.speed_offset_ftps * FT_M / velocity_unit_mps)
        self._lo, self._hi = tf.theta_lo_rad, tf.theta_hi_rad
        self.kink_blend_rad = tf.smooth_rad   # kinks of the clamp blended over ±this (a continuation parameter)
        self._rel = (spec.relation_slope_mps_per_deg * 180.0 / math.pi / velocity_unit_mps,
                     spec.relation_offset_mps / velocity_unit_mps)
        self._line = (spec.line_c1_mps / velocity_unit_mps, spec.line_c2)
        self.idx = None
        self.speed_offset = 0.0      # continuation parameter: EI speed target + offset (nondim)
        self.state_offset: np.ndarray | None = None     # (6,) RTN offset of the EI state (J2-aware guidance)
        self.time_offset_s = 0.0     # its EI time less the Keplerian coast's (for the EI report)
        self._pin = None             # EI range angle held at this value (rad), see range_pin
        self.final_coast_pin: float | None = None   # final coast held at this (nondim), shooting.residual

    @property
    def range_pin(self):
        """Θ_EI held at this value (rad) by one more constraint 1_HAC·r − r_EI cos Θ_pin = 0,
        or None. The EI range window's active bound (docs/usable_ei.md): k grows by one and
        transversality loses one row, so the equation count is unchanged. Only for the sets
        that leave Θ free (not set2/set4, which fix it already)."""
        return self._pin

    @range_pin.setter
    def range_pin(self, value):
        if value is not None:
            if not self.spec.set.pinnable:
                raise ValueError(f"{self.spec.name} fixes the EI range already")
            if self.u is None:
                raise ValueError("a range pin needs the targeted point")
        if (value is None) != (self._pin is None):
            self.idx = None             # the kept transversality rows depend on k
        base = self.spec.set.n_constraints
        self._pin = None if value is None else float(value)
        self.k = base + (value is not None)

    # --- targeting functions, batched ---------------------------------------------------
    def _sat(self, th):
        lo, hi, w = self._lo, self._hi, self.kink_blend_rad
        x = np.real(th)
        if w <= 0:
            return (np.where(x < lo, lo, np.where(x > hi, hi, th)),
                    np.where((x < lo) | (x > hi), 0.0, 1.0))
        s_lo = (th - (lo - w)) / (2 * w)
        s_hi = ((hi + w) - th) / (2 * w)
        val = np.where(x <= lo - w, lo, np.where(x < lo + w, lo + w * s_lo * s_lo,
              np.where(x <= hi - w, th, np.where(x < hi + w, hi - w * s_hi * s_hi, hi))))
        der = np.where(x <= lo - w, 0.0, np.where(x < lo + w, s_lo,
              np.where(x <= hi - w, 1.0, np.where(x < hi + w, s_hi, 0.0))))
        return val, der

    def functions(self, th):
        """γ*(Θ) rad, γ*', V*(Θ) (nondim), V*'."""
        ts, d = self._sat(th)
        return (self._g[0] * ts + self._g[1], self._g[0] * d,
                self._v[0] * ts + self._v[1], self._v[0] * d)

    def theta(self, r):
        rn = np.sqrt(_dot(r, r))
        return np.arccos(_dot(r, self.u) / rn)

    # --- constraints --------------------------------------------------------------------
    def psi_grad(self, r, v):
        """ψ (..., k) and G = ∇ψ (..., 6, k) with respect to (r, V)."""
        tset = self.spec.set
        kind = tset.condition
        zero = np.zeros_like(r)
        rn = np.sqrt(_dot(r, r))
        vn = np.sqrt(_dot(v, v))
        e = lambda a: a[..., None]
        psis = [0.5 * (_dot(r, r) - self.r_ei ** 2)]
        grads = [np.concatenate([r, zero], -1)]
        if tset.zero_crossrange:
            rh = _cross(r, self.u)
            psis.append(_dot(v, rh))
            grads.append(np.concatenate([_cross(self.u, v), rh], -1))
        if tset.fixes_range:
            psis.append(_dot(r, self.u) - self.r_ei * math.cos(self.spec.range_angle_rad))
            grads.append(np.concatenate([np.broadcast_to(self.u, r.shape), zero], -1))
        if kind is Condition.FUNCTIONS:
            cth = _dot(r, self.u) / rn
            th = np.arccos(cth)
            sth = np.sqrt(1 - cth * cth)
            dth_dr = -(self.u - e(cth) * r / e(rn)) / e(rn * sth)
            g, gp, vs, vp = self.functions(th)
            vs = vs + self.speed_offset
            psis.append(_dot(r, v) - vn * self.r_ei * np.sin(g))
            grads.append(np.concatenate([v - e(vn * self.r_ei * np.cos(g) * gp) * dth_dr,
                                         r - v / e(vn) * e(self.r_ei * np.sin(g))], -1))
            psis.append(0.5 * (_dot(v, v) - vs * vs))
            grads.append(np.concatenate([-e(vs * vp) * dth_dr, v], -1))
        elif kind is Condition.RELATION:
            # f = V - a γ - b, γ = asin(r·V / (|r||V|))
            a, b = self._rel
            sg = _dot(r, v) / (rn * vn)
            cg = np.sqrt(1 - sg * sg)
            gam = np.arcsin(sg)
            dg_dr = (v / e(vn) - e(sg) * r / e(rn)) / e(rn * cg)
            dg_dv = (r / e(rn) - e(sg) * v / e(vn)) / e(vn * cg)
            psis.append(vn - a * gam - b - self.speed_offset)
            grads.append(np.concatenate([-a * dg_dr, v / e(vn) - a * dg_dv], -1))
        elif kind is Condition.LINE:
            # v_r - c1 - c2 v_h with v_r = r·V/|r|, v_h = sqrt(V·V - v_r²) (docs/targets.md)
            c1, c2 = self._line
            vr = _dot(r, v) / rn
            vh = np.sqrt(_dot(v, v) - vr * vr)
            dvr_dr = (v - e(vr) * r / e(rn)) / e(rn)
            dvr_dv = r / e(rn)
            dvh_dr = -e(vr / vh) * dvr_dr
            dvh_dv = (v - e(vr) * dvr_dv) / e(vh)
            psis.append(vr - c1 - c2 * vh - self.speed_offset)
            grads.append(np.concatenate([dvr_dr - c2 * dvh_dr, dvr_dv - c2 * dvh_dv], -1))
        elif kind is Condition.FIXED:
            V = self.spec.speed_mps / self.vu
            psis.append(_dot(r, v) - V * self.r_ei * math.sin(math.radians(self.spec.fpa_deg)))
            grads.append(np.concatenate([v, r], -1))
            Vo = V + self.speed_offset
            psis.append(0.5 * (_dot(v, v) - Vo * Vo))
            grads.append(np.concatenate([zero, v], -1))
        if self._pin is not None:
            psis.append(_dot(r, self.u) - self.r_ei * np.cos(self._pin))
            grads.append(np.concatenate([np.broadcast_to(self.u, r.shape), zero], -1))
        return np.stack(psis, -1), np.stack(grads, -1)

    def offset_for(self, r, v) -> float:
        """The speed_offset that makes (r, v) meet the speed-type condition exactly."""
        r = np.asarray(np.real(r), float)
        v = np.asarray(np.real(v), float)
        vn = float(np.linalg.norm(v))
        kind = self.spec.set.condition
        if kind is Condition.FIXED:
            return vn - self.spec.speed_mps / self.vu
        if kind is Condition.FUNCTIONS:
            _, _, vs, _ = self.functions(np.array(float(self.theta(r[None])[0])))
            return vn - float(vs)
        if kind is Condition.LINE:
            c1, c2 = self._line
            vr = float(r @ v) / float(np.linalg.norm(r))
            return vr - c1 - c2 * math.sqrt(max(vn * vn - vr * vr, 0.0))
        a, b = self._rel
        gam = math.asin(float(r @ v) / (np.linalg.norm(r) * vn))
        return vn - a * gam - b

    def shifted(self, r, v):
        """(r, v) moved by state_offset = (δr, ω_N, −ω_T, δv_R, δv_T, δv_N): a radial and
        local-velocity change, then the rotation ω = ω_N·1_N + ω_T·1_T (along- and
        cross-track) of the frame of (r, v). See offset_between (its exact inverse)."""
        if self.state_offset is None:
            return r, v
        o = self.state_offset
        er, et, en = _rtn(r, v)
        r1 = r + o[0] * er
        v1 = v + o[3] * er + o[4] * et + o[5] * en
        return _rotate_vec(r1, en, -et, o[1], o[2]), _rotate_vec(v1, en, -et, o[1], o[2])

    @staticmethod
    def offset_between(rk, vk, rj, vj):
        """The state_offset that takes the EI state (rk, vk) to (rj, vj) (real arrays)."""
        er, et, en = (np.real(x) for x in _rtn(rk, vk))
        uj = rj / np.linalg.norm(rj)
        axis = np.cross(er, uj)
        sn = np.linalg.norm(axis)
        w = axis / sn * math.atan2(sn, float(er @ uj)) if sn > 0 else np.zeros(3)
        o1, o2 = float(w @ en), float(-(w @ et))
        back_v = _rotate_vec(vj, en, -et, -o1, -o2)
        dv = back_v - vk
        return np.array([np.linalg.norm(rj) - np.linalg.norm(rk), o1, o2, dv @ er, dv @ et, dv @ en])

    def residual(self, r, v, pr, pv):
        """ψ (k) followed by the 6-k transversality conditions (at the offset state)."""
        r, v = self.shifted(r, v)
        psi, G = self.psi_grad(r, v)
        lam = np.concatenate([pr, pv], -1)
        GtG = np.swapaxes(G, -1, -2) @ G
        Gtl = np.einsum("...ik,...i->...k", G, lam)
        try:
            nu = np.linalg.solve(GtG, Gtl[..., None])[..., 0]
        except np.linalg.LinAlgError:
            return np.full(lam.shape[:-1] + (6,), np.nan)
        perp = lam - np.einsum("...ik,...k->...i", G, nu)
        if self.idx is None:
            self.choose_rows(np.real(G.reshape(-1, 6, self.k)[0]))
        return np.concatenate([psi, perp[..., self.idx]], -1)

    def choose_rows(self, G):
        """Pick 6-k rows of P that span range(G)⊥ best (pivoted Gram-Schmidt on P)."""
        from scipy.linalg import qr
        P = np.eye(6) - G @ np.linalg.solve(G.T @ G, G.T)
        _, _, piv = qr(P, pivoting=True)
        self.idx = np.sort(piv[: 6 - self.k])
