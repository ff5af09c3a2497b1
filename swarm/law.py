"""Control law (41) with the LTM, as a compiled kernel over an observation set ("view").

The kernel is sans-I/O: it takes what a group controller observes -- positions,
velocities and headings of the aircraft it knows about, which of them are its group
mates, which are broken down, the known obstacle circles and the reference -- and returns
the Cartesian acceleration command u (m/s^2, ENU) for each controlled aircraft, plus the
LTM diagnostics. The in-process runner calls it once per control step for all groups at
once (a view of the whole swarm); a MAVLink group controller calls it for its own members
with the traffic its aircraft report. Same code, same result.

Law (``algorithm.md`` 2.7 and Part 6) for controlled UAV i::

    u_i = - sum_{j in N^alpha_i} C1_i rho_eta(s_ij / r_alpha_s) w1(s_ij; d_ij) sigma_eps(q_i - q_j)
          + sign * sum_j a_ij (p_j - p_i)
          - sum_{nu in N^o_i} C2_i (s_inu - r_o_s) / s_inu^3 sigma_eps(q_i - q^o_nu)
          + k_app * sum_{nu in N^o_i} max(0, closing speed) n_away
          - cap(||qhat_i||_s sigma_eps(qhat_i) + k_slot f(|qhat_i|) qhat_i, u_r_max)
          - c4 (p_i - p^r)

The constants the paper writes as 1 carry units (a sigma-norm is m^2): w1 takes (s_ij - d_ij) / l^2, the
alpha term has the gain 1 / t^2, the consensus a_ij / t, the obstacle terms l^4 / t^2, the structure force
1 / (l^2 t^2), with l = ``LawParams.unit_length`` and t = ``unit_time`` (1 m, 1 s: the paper's law, bit for
bit; ``docs/scale.md``).

View layout (all arrays indexed by view index 0..M-1):
    q [M, 2] m, p [M, 2] m/s, heading [M] rad (ENU), group [M] int, failed [M] bool,
    alive [M] bool, slot [M, 2] m (used for controlled entries), or [M, 4]: slot offset (m) and a
    slot velocity (m/s) added to p^r in the damping term (the detour planner's moving slots).
    Member CSR (static, from :func:`swarm.structure.member_lists`): mem_ptr [M + 1],
    mem_idx [E] (view indices), mem_adj [E] (a_ij), mem_pot [E] (1: alpha potential acts),
    mem_ds [E] (sigma-norm of d_ij).
    Candidate CSR: cand_ptr [M + 1], cand_idx [C]: for each controlled i, every aircraft
    that may be within :meth:`LawParams.search_radius` (a superset is fine; the kernel
    filters by distance).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.kernels import bump_s, psi_o_grad_scale_s, w1_mode_code, w1_s
from swarm.ltm import fov_start, ltm_block_mask_s, ltm_rays_s, ltm_sectors_s, ltm_select_s
from swarm.params import LawParams

__all__ = [
    "pack_law_params",
    "law41_kernel",
    "DIAG_P",
    "DIAG_C1",
    "DIAG_C2",
    "DIAG_INB",
    "DIAG_PPRIME",
    "DIAG_D",
    "DIAG_NOBS",
    "DIAG_KSTAR",
    "N_DIAG",
]

# packed parameter vector layout
_EPS, _ETA, _RA_S, _RO, _RO_S, _W1, _KAPPA, _TAU1, _TAU2, _DM, _DB, _RLTM, _RUAV, _PMIN = range(14)
_LTMC, _FOV0, _LNORM, _C4, _URMAX, _CSIGN, _ALLOBS, _TLA, _KAPP, _MU, _MO, _SFLOOR = range(14, 26)
_RMATE, _MUNIT = 26, 27  # mate radius, aircraft gain
_GWK, _GWR, _GWV = 28, 29, 30  # give-way gain, radius, speed
_LACPA = 31  # look-ahead mode: 1 closest point of approach, 0 endpoint
_SLK, _SLE = 32, 33  # slide gain, slide error threshold
_SLM = 34  # slide side: 0 from the obstacle push, 1 toward the LTM-selected sector
_KLIN = 35  # linear slot-tracking gain added to the structure force
_KLINR2 = 36  # squared radius of the linear term's fade-out (inf: everywhere)
_S0, _INV_T, _KO, _KR, _GWV0, _GWA = 37, 38, 39, 40, 41, 42  # unit constants (LawParams.unit_length/unit_time)
_NSCALAR = 43
_SELTAB = 43  # binary-mode LTM selection table: 32 sector patterns x (k*, P', inB)
_NPARAM = _SELTAB + 3 * 32

DIAG_P, DIAG_C1, DIAG_C2, DIAG_INB, DIAG_PPRIME, DIAG_D, DIAG_NOBS, DIAG_KSTAR = range(8)
N_DIAG = 8


def pack_law_params(p: LawParams) -> np.ndarray:
    """Pack :class:`LawParams` into the float64 vector the kernel reads."""
    v = np.zeros(_NPARAM)
    v[_EPS] = p.eps
    v[_ETA] = p.eta
    v[_RA_S] = p.r_alpha_s
    v[_RO] = p.r_o
    v[_RO_S] = p.r_o_s
    v[_W1] = w1_mode_code(p.w1_mode)
    v[_KAPPA] = p.kappa
    v[_TAU1] = p.tau1
    v[_TAU2] = p.tau2
    v[_DM] = p.delta_m
    v[_DB] = p.delta_b
    v[_RLTM] = p.r_ltm
    v[_RUAV] = p.r_uav
    v[_PMIN] = p.p_min
    v[_LTMC] = 1.0 if p.ltm_mode == "continuous" else 0.0
    v[_FOV0] = fov_start(p.ltm_frame)
    v[_LNORM] = 1.0 if p.lambda_normalised else 0.0
    v[_C4] = p.c4
    v[_URMAX] = p.u_r_max
    v[_CSIGN] = p.consensus_sign
    v[_ALLOBS] = 1.0 if p.all_aircraft_obstacles else 0.0
    v[_TLA] = p.lookahead_tau
    v[_KAPP] = p.k_app
    v[_MU] = p.body_margin_uav
    v[_MO] = p.body_margin_obstacle
    v[_SFLOOR] = p.s_floor
    v[_RMATE] = p.mate_radius
    v[_MUNIT] = p.aircraft_gain
    v[_GWK] = p.give_way_gain
    v[_GWR] = p.give_way_radius
    v[_GWV] = p.give_way_speed
    v[_LACPA] = 1.0 if p.lookahead_mode == "cpa" else 0.0
    v[_SLK] = p.slide_gain
    v[_SLE] = p.slide_error
    v[_SLM] = 1.0 if p.slide_side == "ltm" else 0.0
    v[_KLIN] = p.slot_gain
    v[_KLINR2] = p.slot_gain_radius ** 2 if math.isfinite(p.slot_gain_radius) else math.inf
    # The constants the paper writes as 1, in the units l = unit_length (m), t = unit_time (s)
    # (docs/scale.md); with l = t = 1 every product below is by exactly 1.0.
    ul, ut = p.unit_length, p.unit_time
    v[_S0] = ul * ul  # sigma-norms are m^2: w1 takes (s - d_s) / l^2
    v[_INV_T] = 1.0 / ut  # consensus gain (1/s); its square is the in-group potential's gain (1/s^2)
    v[_KO] = ul ** 4 / (ut * ut)  # obstacle potential gradient (m^-4) x l^4 / t^2 -> m/s^2 per m
    v[_KR] = 1.0 / (ul * ul * ut * ut)  # structure force ||qhat||_s sigma(qhat) (m^3) -> m/s^2
    v[_GWV0] = 0.4 * ul / ut  # give-way: full strength at this formation-relative speed (m/s)
    v[_GWA] = 0.5 * ul  # give-way: acts on UAVs less than this far behind the mover's position (m)
    # In binary mode the selection depends only on which of the 5 sectors are clear, so it
    # is tabulated once here with the same ltm_select_s the continuous mode calls per UAV.
    t = np.empty(5)
    for code in range(32):
        for k in range(5):
            t[k] = 1.0 if (code >> k) & 1 else 0.0
        kstar, pprime, inb = ltm_select_s(t, v[_FOV0], False)
        v[_SELTAB + 3 * code: _SELTAB + 3 * code + 3] = (kstar, pprime, 1.0 if inb else 0.0)
    return v


@njit(cache=True, inline="always")
def _sig(z: float, eps: float) -> float:
    return (math.sqrt(1.0 + eps * z * z) - 1.0) / eps


@njit(cache=True, error_model="numpy")
def _obstacle_push(zx: float, zy: float, dist_eff: float, c2: float, r_cut_s: float, prm: np.ndarray
                   ) -> tuple[float, float]:
    """-C2 grad psi_o for an obstacle-set member at vector z = q_i - q_o (|z| > 0).

    ``dist_eff`` = distance - margin (m) and ``r_cut_s`` = sigma-norm of (r_o - margin):
    with a body margin the potential is singular at the collision distance and still
    vanishes (C^1) at the real distance r_o. Returns the force on i (m/s^2)."""
    eps = prm[_EPS]
    norm = math.sqrt(zx * zx + zy * zy)
    de = dist_eff if dist_eff > 0.0 else 0.0
    k = math.sqrt(1.0 + eps * de * de)
    s = (k - 1.0) / eps
    if s < prm[_SFLOOR]:
        s = prm[_SFLOOR]
        k = eps * s + 1.0
        de = math.sqrt((k * k - 1.0) / eps)
    g = psi_o_grad_scale_s(s, r_cut_s) * prm[_KO]  # <= 0
    # sigma_eps of the effective vector (direction of z, length de) = z de / (|z| k)
    scale = de / (norm * k)
    return -c2 * g * zx * scale, -c2 * g * zy * scale


@njit(cache=True, error_model="numpy")
def _law41_range(t_lo: int, t_hi: int, ctrl: np.ndarray, q: np.ndarray, p: np.ndarray, heading: np.ndarray,
                 group: np.ndarray, failed: np.ndarray, alive: np.ndarray, slot: np.ndarray,
                 mem_ptr: np.ndarray, mem_idx: np.ndarray, mem_adj: np.ndarray, mem_pot: np.ndarray,
                 mem_ds: np.ndarray, cand_ptr: np.ndarray, cand_idx: np.ndarray,
                 obs_c: np.ndarray, obs_r: np.ndarray, qr: np.ndarray, pr: np.ndarray, prm: np.ndarray,
                 u_out: np.ndarray, diag: np.ndarray) -> None:
    """Law (41) for ctrl[t_lo:t_hi] (see :func:`law41_kernel`).

    Theory of operation: one pass over each UAV's candidates does the LTM occlusion, the
    distance factor, the give-way term and the obstacle set. Obstacle pushes that carry
    the LTM gain C2 are accumulated per unit gain and scaled once C2 is known (they are
    linear in C2), so no candidate is visited twice.
    """
    eps = prm[_EPS]
    r_ltm = prm[_RLTM]
    r_uav = prm[_RUAV]
    r_o = prm[_RO]
    tla = prm[_TLA]
    all_obs = prm[_ALLOBS] > 0.5
    continuous = prm[_LTMC] > 0.5
    fov0 = prm[_FOV0]
    k_app = prm[_KAPP]
    cpa = prm[_LACPA] > 0.5
    margin = prm[_MU]
    air_gain = prm[_MUNIT]
    gw_k = prm[_GWK]
    gw_r2 = prm[_GWR] * prm[_GWR]
    u_r_max2 = prm[_URMAX] * prm[_URMAX]
    slot_vel = slot.shape[1] >= 4
    n_obs_c = obs_c.shape[0]
    max_occ = 8
    for t in range(t_lo, t_hi):
        c = cand_ptr[ctrl[t] + 1] - cand_ptr[ctrl[t]]
        if c + n_obs_c > max_occ:
            max_occ = c + n_obs_c
    ltm_reach_sq = (r_ltm + r_uav) ** 2
    reach_uav_sq = r_o * r_o
    r_mate = min(prm[_RMATE], r_o)
    reach_mate_sq = r_mate * r_mate
    # body margins shift the potential: singular at the margin, zero at the real cut-off
    cut_uav_s = _sig(r_o - margin, eps)
    cut_mate_s = _sig(r_mate - margin, eps)
    margin_o = prm[_MO]
    cut_obs_s = _sig(r_o - margin_o, eps)
    # An aircraft j can only enter the obstacle set if its look-ahead point gets within r_o:
    # |z + th (p_i - p_j)| >= |z| - tla (|p_i| + |p_j|), so with the fastest speed in the view
    # every candidate farther than far_i = r_o + tla (|p_i| + p_max) (plus a margin far above
    # round-off) is skipped before anything else of it is loaded -- exactly what the tests
    # below would conclude.
    pmax2 = 0.0
    for j in range(q.shape[0]):
        if alive[j]:
            pj2 = p[j, 0] * p[j, 0] + p[j, 1] * p[j, 1]
            if pj2 > pmax2:
                pmax2 = pj2
    p_max = math.sqrt(pmax2)
    reach_fixed = r_ltm + r_uav
    if gw_k > 0.0 and prm[_GWR] > reach_fixed:
        reach_fixed = prm[_GWR]
    # lambda of (41) for D = R_LTM, the same expressions as below
    if prm[_LNORM] > 0.5:
        lam_free_b = math.exp(-prm[_DB] * (r_ltm - r_ltm))
        lam_free_m = math.exp(-prm[_DM] * (r_ltm - r_ltm))
    else:
        lam_free_b = math.exp(prm[_DB] * r_ltm)
        lam_free_m = math.exp(prm[_DM] * r_ltm)
    rel = np.empty(max_occ)
    half = np.empty(max_occ)
    tsec = np.empty(5)
    ray_x = np.empty(6)
    ray_y = np.empty(6)
    for t in range(t_lo, t_hi):
        i = ctrl[t]
        qx = q[i, 0]
        qy = q[i, 1]
        px = p[i, 0]
        py = p[i, 1]
        hdg = heading[i]
        gi = group[i]
        n_occ = 0
        dmin = r_ltm
        n_set = 0
        ux = 0.0  # forces independent of C1, C2
        uy = 0.0
        cx2 = 0.0  # obstacle pushes per unit C2
        cy2 = 0.0
        ox = 0.0  # obstacle pushes with a constant gain (part of ux, uy; kept for the slide term)
        oy = 0.0
        blocked = 0  # bit k: sector k blocked (binary mode)
        far = r_o + (tla * (math.sqrt(px * px + py * py) + p_max) if tla > 0.0 else 0.0)
        far = 1e-6 + 1.000001 * max(far, reach_fixed)
        far_sq = far * far
        if not continuous:
            ltm_rays_s(hdg, fov0, ray_x, ray_y)
        # ---------------- aircraft: LTM occluders, distance factor, give way, obstacle set ----------
        for e in range(cand_ptr[i], cand_ptr[i + 1]):
            j = cand_idx[e]
            if j == i or not alive[j]:
                continue
            zx = qx - q[j, 0]
            zy = qy - q[j, 1]
            d0sq = zx * zx + zy * zy
            if d0sq <= 0.0 or d0sq >= far_sq:
                continue
            mate = group[j] == gi and not failed[j]
            if d0sq < ltm_reach_sq:
                # square roots only where a distance is really needed
                if continuous:
                    dist = math.sqrt(d0sq)
                    b = math.atan2(-zy, -zx) - hdg
                    rel[n_occ] = b - 2.0 * math.pi * math.ceil((b - math.pi) / (2.0 * math.pi))
                    half[n_occ] = math.asin(min(1.0, r_uav / dist))
                    n_occ += 1
                elif blocked != 31:
                    rad = r_uav if d0sq >= r_uav * r_uav else math.sqrt(d0sq)
                    blocked |= ltm_block_mask_s(-zx, -zy, rad, ray_x, ray_y)
                if not mate and d0sq < dmin * dmin:
                    dmin = math.sqrt(d0sq)
            if gw_k > 0.0 and not mate and d0sq < gw_r2:
                # give way: j moves through the formation with w = p_j - p^r; slide out of its path
                wx = p[j, 0] - pr[0]
                wy = p[j, 1] - pr[1]
                wn = math.sqrt(wx * wx + wy * wy)
                if wn > prm[_GWV]:
                    wx /= wn
                    wy /= wn
                    along = zx * wx + zy * wy
                    if along > -prm[_GWA]:
                        ppx = zx - along * wx
                        ppy = zy - along * wy
                        pn = math.sqrt(ppx * ppx + ppy * ppy)
                        if pn < 2e-6 * prm[_GWA]:  # 1e-6 l
                            ppx = -wy
                            ppy = wx
                            pn = 1.0
                        gain = gw_k * min(1.0, wn / prm[_GWV0]) * bump_s(math.sqrt(d0sq) / prm[_GWR], 0.5)
                        ux += gain * ppx / pn
                        uy += gain * ppy / pn
            if mate and not all_obs:
                continue
            rvx = px - p[j, 0]
            rvy = py - p[j, 1]
            th = tla
            if cpa and tla > 0.0:
                rv2 = rvx * rvx + rvy * rvy
                th = -(zx * rvx + zy * rvy) / rv2 if rv2 > 1e-12 else 0.0
                th = 0.0 if th < 0.0 else (tla if th > tla else th)
            lx = zx + th * rvx
            ly = zy + th * rvy
            d1sq = lx * lx + ly * ly if tla > 0.0 else d0sq
            if min(d0sq, d1sq) >= (reach_mate_sq if mate else reach_uav_sq):
                continue
            d0 = math.sqrt(d0sq)
            wx = zx
            wy = zy
            dsel = d0
            if d1sq < d0sq and d1sq > 1e-18:
                wx = lx
                wy = ly
                dsel = math.sqrt(d1sq)
            deff = dsel - margin
            lim_j = (r_mate if mate else r_o) - margin
            cut_s = cut_mate_s if mate else cut_uav_s
            if deff >= lim_j:
                continue
            n_set += 1
            if air_gain > 0.0:
                fx, fy = _obstacle_push(wx, wy, deff, air_gain, cut_s, prm)
                ux += fx
                uy += fy
                ox += fx
                oy += fy
            else:
                fx, fy = _obstacle_push(wx, wy, deff, 1.0, cut_s, prm)
                cx2 += fx
                cy2 += fy
            if k_app > 0.0 and d0 - margin < lim_j:
                closing = -(zx * rvx + zy * rvy) / d0
                if closing > 0.0:
                    ux += k_app * closing * zx / d0
                    uy += k_app * closing * zy / d0
        # ---------------- physical circles: LTM, distance factor, obstacle set ----------------------
        # a circle farther than max(R_LTM, r_o + tau |p_i|) from its surface can affect nothing here
        reach_c = max(r_ltm, r_o + tla * math.sqrt(px * px + py * py))
        for o in range(n_obs_c):
            cx = qx - obs_c[o, 0]
            cy = qy - obs_c[o, 1]
            cn2 = cx * cx + cy * cy
            if cn2 >= (obs_r[o] + reach_c) ** 2:
                continue
            cn = math.sqrt(cn2)
            if cn <= 1e-9:
                continue
            d0 = cn - obs_r[o]
            if d0 < r_ltm:
                if continuous:
                    b = math.atan2(-cy, -cx) - hdg
                    rel[n_occ] = b - 2.0 * math.pi * math.ceil((b - math.pi) / (2.0 * math.pi))
                    half[n_occ] = math.asin(min(1.0, obs_r[o] / cn))
                    n_occ += 1
                else:
                    blocked |= ltm_block_mask_s(-cx, -cy, min(obs_r[o], cn), ray_x, ray_y)
                sd = d0 if d0 > 0.0 else 0.0
                if sd < dmin:
                    dmin = sd
            wx = cx
            wy = cy
            dsel = d0
            if tla > 0.0:
                th = tla
                if cpa:
                    pv2 = px * px + py * py
                    th = -(cx * px + cy * py) / pv2 if pv2 > 1e-12 else 0.0
                    th = 0.0 if th < 0.0 else (tla if th > tla else th)
                lx = cx + th * px
                ly = cy + th * py
                ln = math.sqrt(lx * lx + ly * ly)
                d1 = ln - obs_r[o]
                if d1 < d0 and ln > 1e-9:
                    wx = lx
                    wy = ly
                    dsel = d1
            deff = dsel - margin_o
            if deff >= r_o - margin_o:
                continue
            n_set += 1
            fx, fy = _obstacle_push(wx, wy, deff, 1.0, cut_obs_s, prm)
            cx2 += fx
            cy2 += fy
            if k_app > 0.0 and d0 < r_o:
                closing = -(cx * px + cy * py) / cn
                if closing > 0.0:
                    ux += k_app * closing * cx / cn
                    uy += k_app * closing * cy / cn
        # ---------------- LTM result: P, C1, C2 --------------------------------------------------
        if continuous:
            ltm_sectors_s(rel, half, n_occ, fov0, continuous, tsec)
            kstar, pprime, in_b = ltm_select_s(tsec, fov0, continuous)
        else:
            code = 31 & ~blocked
            base = _SELTAB + 3 * code
            kstar = int(prm[base])
            pprime = prm[base + 1]
            in_b = prm[base + 2] > 0.5
        delta = prm[_DB] if in_b else prm[_DM]
        if dmin == r_ltm:  # nothing within R_LTM (most UAVs): the same exp, computed once
            lam = lam_free_b if in_b else lam_free_m
        elif prm[_LNORM] > 0.5:
            lam = math.exp(-delta * (r_ltm - dmin))
        else:
            lam = math.exp(delta * dmin)
        pp = pprime * lam
        c1 = 1.0 + prm[_TAU1] * pp
        c2 = 1.0 + prm[_TAU2] / max(pp, prm[_PMIN])
        ux += c2 * cx2
        uy += c2 * cy2
        ox += c2 * cx2
        oy += c2 * cy2
        # (alpha potential and consensus over group members: pairwise, in _law41_members)
        # ---------------- structure (reference) force, capped -----------------------------------
        hx = qx - qr[0] - slot[i, 0]
        hy = qy - qr[1] - slot[i, 1]
        hn2 = hx * hx + hy * hy
        kh = math.sqrt(1.0 + eps * hn2)
        g = (kh - 1.0) / (eps * kh) * prm[_KR]  # ||qhat||_s / sqrt(1 + eps ||qhat||^2), per l^2 t^2
        if prm[_KLIN] > 0.0:
            if hn2 < prm[_KLINR2]:
                fx = 1.0 - hn2 / prm[_KLINR2]  # (1 - (|qhat| / radius)^2)^2: C^1 fade-out; 1 when radius = inf
                g += prm[_KLIN] * fx * fx
        gx = g * hx
        gy = g * hy
        gm2 = g * g * hn2
        if gm2 > u_r_max2:
            c = prm[_URMAX] / math.sqrt(gm2)
            gx *= c
            gy *= c
        ux -= gx
        uy -= gy
        if prm[_SLK] > 0.0 and hn2 > prm[_SLE] * prm[_SLE]:
            frn = math.sqrt(gx * gx + gy * gy)
            if frn > 0.0:
                opp = (ox * gx + oy * gy) / frn  # > 0: obstacle push opposes the pull -g
                if opp > 0.0:
                    tlx = gy / frn  # left normal of the pull direction (-gx, -gy)
                    tly = -gx / frn
                    lat = ox * tlx + oy * tly
                    if prm[_SLM] > 0.5 and pprime > 0.0:
                        # toward the brightest sector (the LTM's flyable direction)
                        ang = hdg + fov0 + (kstar + 0.5) * (math.pi / 3.0)
                        lat = math.cos(ang) * tlx + math.sin(ang) * tly
                    side = -1.0 if lat < 0.0 else 1.0
                    mag = prm[_SLK] * min(opp, frn)
                    ux += side * mag * tlx
                    uy += side * mag * tly
        # ---------------- damping toward the reference velocity ---------------------------------
        if slot_vel:
            ux -= prm[_C4] * (px - pr[0] - slot[i, 2])
            uy -= prm[_C4] * (py - pr[1] - slot[i, 3])
        else:
            ux -= prm[_C4] * (px - pr[0])
            uy -= prm[_C4] * (py - pr[1])
        u_out[t, 0] = ux
        u_out[t, 1] = uy
        diag[t, DIAG_P] = pp
        diag[t, DIAG_C1] = c1
        diag[t, DIAG_C2] = c2
        diag[t, DIAG_INB] = 1.0 if in_b else 0.0
        diag[t, DIAG_PPRIME] = pprime
        diag[t, DIAG_D] = dmin
        diag[t, DIAG_NOBS] = n_set
        diag[t, DIAG_KSTAR] = kstar


@njit(cache=True, error_model="numpy")
def _law41_members(ctrl: np.ndarray, q: np.ndarray, p: np.ndarray, failed: np.ndarray, alive: np.ndarray,
                   mem_ptr: np.ndarray, mem_idx: np.ndarray, mem_adj: np.ndarray, mem_pot: np.ndarray,
                   mem_ds: np.ndarray, prm: np.ndarray, u_out: np.ndarray, diag: np.ndarray) -> None:
    """Add the in-group terms of (41) -- alpha potential (with each UAV's own C1) and
    consensus -- to ``u_out``, visiting each member pair once.

    The member lists are symmetric (j lists i when i lists j, with the same d_ij, a_ij and
    potential flag), so for a pair of controlled UAVs the shared factor
    rho(s/r_alpha_s) w1(s; d_ij) / sqrt(1 + eps ||z||^2) is computed once and applied with C1_i
    to i and with C1_j (and the opposite sign) to j. A member that is not controlled in this
    view only contributes to the controlled side.
    """
    m = q.shape[0]
    tpos = np.full(m, -1, dtype=np.int64)
    for t in range(ctrl.shape[0]):
        tpos[ctrl[t]] = t
    eps = prm[_EPS]
    inv_ra_s = 1.0 / prm[_RA_S]
    eta = prm[_ETA]
    w1_mode = int(prm[_W1])
    kappa = prm[_KAPPA]
    csign = prm[_CSIGN] * prm[_INV_T]  # a_ij / t (1/s)
    k_alpha = prm[_INV_T] * prm[_INV_T]  # 1 / t^2
    s0 = prm[_S0]
    for t in range(ctrl.shape[0]):
        i = ctrl[t]
        c1i = diag[t, DIAG_C1]
        # i's own row and its running sums live in registers for the pass over its members
        # (no member is i itself, so the j-side updates below never touch row t; same order
        # of additions as accumulating in u_out directly)
        qix = q[i, 0]
        qiy = q[i, 1]
        pix = p[i, 0]
        piy = p[i, 1]
        sux = u_out[t, 0]
        suy = u_out[t, 1]
        for e in range(mem_ptr[i], mem_ptr[i + 1]):
            j = mem_idx[e]
            tj = tpos[j]
            if (tj >= 0 and j < i) or not alive[j] or failed[j]:
                continue
            zx = qix - q[j, 0]
            zy = qiy - q[j, 1]
            fx = 0.0
            fy = 0.0
            if mem_pot[e] > 0.0:
                kz = math.sqrt(1.0 + eps * (zx * zx + zy * zy))
                sz = (kz - 1.0) / eps
                x = sz * inv_ra_s
                rho = 1.0 if x < eta else bump_s(x, eta)
                g = k_alpha * rho * w1_s(sz / s0, mem_ds[e] / s0, w1_mode, kappa) / kz
                fx = g * zx
                fy = g * zy
            a = mem_adj[e] * csign
            cx = a * (p[j, 0] - pix)
            cy = a * (p[j, 1] - piy)
            sux += cx - c1i * fx
            suy += cy - c1i * fy
            if tj >= 0:
                c1j = diag[tj, DIAG_C1]
                u_out[tj, 0] += c1j * fx - cx
                u_out[tj, 1] += c1j * fy - cy
        u_out[t, 0] = sux
        u_out[t, 1] = suy


@njit(cache=True, error_model="numpy")
def law41_kernel(ctrl: np.ndarray, q: np.ndarray, p: np.ndarray, heading: np.ndarray, group: np.ndarray,
                 failed: np.ndarray, alive: np.ndarray, slot: np.ndarray,
                 mem_ptr: np.ndarray, mem_idx: np.ndarray, mem_adj: np.ndarray, mem_pot: np.ndarray,
                 mem_ds: np.ndarray, cand_ptr: np.ndarray, cand_idx: np.ndarray,
                 obs_c: np.ndarray, obs_r: np.ndarray, qr: np.ndarray, pr: np.ndarray, prm: np.ndarray,
                 u_out: np.ndarray, diag: np.ndarray) -> None:
    """Evaluate law (41) for the controlled view entries ``ctrl`` [K].

    Outputs ``u_out`` [K, 2] (m/s^2, ENU) and ``diag`` [K, N_DIAG] (P, C1, C2, inB, P', D,
    obstacle-set size, selected sector). See the module docstring for the view layout.
    Two passes: per UAV (LTM, gains, obstacle set, structure, damping), then per member pair.
    (Single-threaded on purpose: numba's parallel regions cost more than they save here.)
    """
    _law41_range(0, ctrl.shape[0], ctrl, q, p, heading, group, failed, alive, slot, mem_ptr, mem_idx, mem_adj,
                 mem_pot, mem_ds, cand_ptr, cand_idx, obs_c, obs_r, qr, pr, prm, u_out, diag)
    _law41_members(ctrl, q, p, failed, alive, mem_ptr, mem_idx, mem_adj, mem_pot, mem_ds, prm, u_out, diag)
