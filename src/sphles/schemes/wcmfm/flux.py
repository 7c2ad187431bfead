"""The MFM pair flux: momentum change rate of particle a from its face with particle b.

Paper eq. (4.2): M_i dv_i/dt = sum_j [-p*_ij A_ij + (tau_visc + tau_SFS)_ij A_ij].
Composition of the pure pieces in geometry, gradients, riemann and viscosity:
face area -> reconstruction to the face midpoint with the limited gradients -> pairwise
limiter -> Riemann problem in the frame moving with v_f = (v_a + v_b)/2 along n = A/|A| ->
pressure and viscous momentum flux (docs/method.md sections 2-5).

Particle data are passed as tuples:
  P = (V, H, rho, p, vx, vy, vz, m, FCE, c, 1/H), B = 6-tuple (symmetric E^-1), grho, gp = 3-tuples,
  J = 9-tuple velocity gradient (row-major), eta_sfs = eddy viscosity.
"""
import math

from ...jit import physics
from ...kernels import kernel_w_dw_inv
from .geometry import FCE_LEAKY_FACE, face_area
from .gradients import pairwise_limit
from .riemann import (STAR_PRESSURE_GIZMO, hllc_lab_flux, interface_pressure,
                      interface_pressure_gizmo, kt_lab_flux, kt_momentum_flux,
                      pressure_cap, scaled_jump_velocities, upwind_factor)
from .viscosity import (VISC_GIZMO, VISC_GIZMO_LAB, face_viscosity, gizmo_viscous_face_force,
                        lab_frame_cap, viscous_face_force)

RIEMANN_HLLC = 0
RIEMANN_KT = 1
RIEMANN_IDS = {"hllc": RIEMANN_HLLC, "kt": RIEMANN_KT}

FRAME_LAGRANGIAN = 0
FRAME_EULERIAN = 1
FRAME_IDS = {"lagrangian": FRAME_LAGRANGIAN, "eulerian": FRAME_EULERIAN}


@physics(inline="always")
def reconstruct_pair(fa, fb, ga, gb, hx, hy, hz, psi1, psi2, positive, first_order):
    """Face values of one field from a and from b (face at x_a + (hx, hy, hz)), limited
    pairwise (sign-preserving for the positive quantities rho and p).  ``first_order``
    gives the particle values themselves (the safeguard for a leaky face)."""
    if first_order:
        return fa, fb
    face_a = fa + ga[0] * hx + ga[1] * hy + ga[2] * hz
    face_b = fb - (gb[0] * hx + gb[1] * hy + gb[2] * hz)
    return pairwise_limit(fa, fb, face_a, face_b, psi1, psi2, positive)


@physics(inline="always")
def pair_flux(dx, dy, dz, r, rinv, Pa, Ba, gra, gpa, Ja, sfs_a, Pb, Bb, grb, gpb, Jb, sfs_b,
              prm):
    """Mass and momentum change rates (dm, Fx, Fy, Fz) of a from its face with b (b
    receives exactly the negatives), the face area vector (Ax, Ay, Az) = A_ab and |A_ab|.

    (dx, dy, dz) = x_b - x_a (minimum image), r its length, rinv = 1/r; P, B, grho, gp, J,
    eta_sfs of a and b as in the module docstring; ``prm`` the scheme's record
    (schemes/wcmfm SchemeParams), of which the flux reads kid (the kernel), frame, riemann,
    psi1/psi2 (pairwise limiter), p_cap_factor, upwind_scale/switch/threshold, p_offset,
    eta, visc_mode, visc_limit and dt_inv.
    Lagrangian frame (MFM): the face moves with the contact, dm = 0, F = -p* A (+ viscous).
    Eulerian frame: fixed particles, the lab-frame flux (mass and momentum, advective part
    included) through A: dm = -F_m |A|, F = -F_P |A| (+ viscous).  dt_inv is 1/dt of the step
    the rates are for (0 before the first step; used by the GIZMO-type viscous limiter
    only); p_cap_factor scales the bound on p* (:func:`riemann.pressure_cap`); upwind_scale
    z scales the face-frame normal velocity jump of the Lagrangian Riemann problem
    (:func:`riemann.scaled_jump_velocities`) and the whole velocity jump of the Eulerian one
    (:func:`_scaled_lab_jump`), as a floor under the local switch ``upwind_switch``
    (:func:`riemann.upwind_factor`).
    ``p_offset`` is subtracted from the face pressure of the momentum flux (0: as GIZMO;
    p_ref: ``scheme.flux_pressure = "relative"``): a uniform pressure exerts no net force on
    a closed volume, so in the continuum nothing changes, while discretely the force
    p_offset sum_j A_ij of a particle whose faces do not close (docs/method.md section 4)
    is removed.  The sound speed of the face's Riemann problem and viscous signal speed is
    the larger of the two particles' (c_s for the linear EOS; GIZMO takes the larger of the
    reconstructed states', which differ from the particles' by O(H grad c)).

    Inlined into its caller (jit.physics ``inline``): as a call, its ~80 scalar arguments
    went through the stack for every pair (30 % of the CPU force pass).
    """
    Va, Ha, rhoa, pa, vxa, vya, vza, ma, fcea, ca, hinva = Pa
    Vb, Hb, rhob, pb, vxb, vyb, vzb, mb, fceb, cb, hinvb = Pb
    c_s = max(ca, cb)
    # (geometry.pair_face_area computes the same; spelt out here, where the extra call level
    # costs 2-3 % of the force pass: measured with benchmarks/compare_revisions.py)
    Wa = 0.0
    dWa = 0.0
    Wb = 0.0
    dWb = 0.0
    if r < Ha:
        Wa, dWa = kernel_w_dw_inv(prm.kid, r, hinva)
    if r < Hb:
        Wb, dWb = kernel_w_dw_inv(prm.kid, r, hinvb)
    Ax, Ay, Az = face_area(dx, dy, dz, r, Va, Wa, dWa, Ba, Vb, Wb, dWb, Bb)
    Aabs = math.sqrt(Ax * Ax + Ay * Ay + Az * Az)
    if not (Aabs > 0.0):
        return 0.0, 0.0, 0.0, 0.0, Ax, Ay, Az, Aabs
    ainv = 1.0 / Aabs
    nx = Ax * ainv
    ny = Ay * ainv
    nz = Az * ainv

    hx = 0.5 * dx
    hy = 0.5 * dy
    hz = 0.5 * dz
    fo = 0.5 * (fcea + fceb) > FCE_LEAKY_FACE     # a leaky face: first-order states
    psi1 = prm.psi1
    psi2 = prm.psi2
    vsign = prm.velocity_sign     # GIZMO's sign preservation of the velocities too
    rho_L, rho_R = reconstruct_pair(rhoa, rhob, gra, grb, hx, hy, hz, psi1, psi2, True, fo)
    p_L, p_R = reconstruct_pair(pa, pb, gpa, gpb, hx, hy, hz, psi1, psi2, True, fo)
    vx_L, vx_R = reconstruct_pair(vxa, vxb, (Ja[0], Ja[1], Ja[2]), (Jb[0], Jb[1], Jb[2]),
                                  hx, hy, hz, psi1, psi2, vsign, fo)
    vy_L, vy_R = reconstruct_pair(vya, vyb, (Ja[3], Ja[4], Ja[5]), (Jb[3], Jb[4], Jb[5]),
                                  hx, hy, hz, psi1, psi2, vsign, fo)
    vz_L, vz_R = reconstruct_pair(vza, vzb, (Ja[6], Ja[7], Ja[8]), (Jb[6], Jb[7], Jb[8]),
                                  hx, hy, hz, psi1, psi2, vsign, fo)
    dm = 0.0
    if prm.frame == FRAME_EULERIAN:
        vx_L, vy_L, vz_L, vx_R, vy_R, vz_R = _scaled_lab_jump(
            vxa, vya, vza, vxb, vyb, vzb, vx_L, vy_L, vz_L, vx_R, vy_R, vz_R, nx, ny, nz,
            prm.upwind_scale, prm.upwind_switch, prm.upwind_threshold)
        if prm.riemann == RIEMANN_KT:
            fm, px, py, pz = kt_lab_flux(rho_L, vx_L, vy_L, vz_L, p_L, rho_R, vx_R, vy_R,
                                         vz_R, p_R, nx, ny, nz, c_s)
        else:
            fm, px, py, pz = hllc_lab_flux(rho_L, vx_L, vy_L, vz_L, p_L, rho_R, vx_R, vy_R,
                                           vz_R, p_R, nx, ny, nz, c_s)
            if not (math.isfinite(fm) and math.isfinite(px) and math.isfinite(py)
                    and math.isfinite(pz)):
                fm, px, py, pz = kt_lab_flux(rhoa, vxa, vya, vza, pa, rhob, vxb, vyb, vzb,
                                             pb, nx, ny, nz, c_s)
        dm = -fm * Aabs
        Fx = -px * Aabs + prm.p_offset * Ax
        Fy = -py * Aabs + prm.p_offset * Ay
        Fz = -pz * Aabs + prm.p_offset * Az
    else:
        # Lagrangian: the face frame moves with v_f = (v_a + v_b)/2; only normal
        # components enter p*, their jump scaled by the upwind factor.
        vL, vR, dvn = _face_frame_normal_velocities(vxa, vya, vza, vxb, vyb, vzb, vx_L,
                                                    vy_L, vz_L, vx_R, vy_R, vz_R, nx, ny, nz)
        vL, vR = scaled_jump_velocities(
            vL, vR, upwind_factor(vL, vR, 2.0 * dvn, prm.upwind_scale, prm.upwind_switch,
                                  prm.upwind_threshold))
        g = 0.0
        pstar = math.nan
        if prm.riemann == RIEMANN_KT:
            pstar, g = kt_momentum_flux(rho_L, vL, p_L, rho_R, vR, p_R, c_s)
            if not math.isfinite(g):
                pstar = math.nan
        if not math.isfinite(pstar):
            # HLLC, and the fallback of a non-finite KT flux
            g = 0.0
            p_max = _pressure_cap(Pa, Pb, dx, dy, dz, rinv, nx, ny, nz, prm.p_cap_factor)
            if prm.star_pressure == STAR_PRESSURE_GIZMO:
                pstar = interface_pressure_gizmo(rho_L, vL, p_L, rho_R, vR, p_R,
                                                 rhoa, dvn, pa, rhob, -dvn, pb, p_max,
                                                 prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
            else:
                pstar = interface_pressure(rho_L, vL, p_L, rho_R, vR, p_R,
                                           rhoa, dvn, pa, rhob, -dvn, pb, c_s, p_max)
        Fx = -(pstar - prm.p_offset) * Ax
        Fy = -(pstar - prm.p_offset) * Ay
        Fz = -(pstar - prm.p_offset) * Az
        if g != 0.0:       # KT's velocity-jump term of the momentum flux
            Fx -= g * Aabs * (vx_R - vx_L)
            Fy -= g * Aabs * (vy_R - vy_L)
            Fz -= g * Aabs * (vz_R - vz_L)

    eta_f = face_viscosity(prm.eta, sfs_a, sfs_b, prm.visc_mode)
    if eta_f > 0.0:
        vx, vy, vz = _viscous_force(dx, dy, dz, r, rinv, Ja, Jb, vxb - vxa, vyb - vya,
                                    vzb - vza, eta_f, prm.visc_limit, c_s, Ax, Ay, Az, Aabs,
                                    nx, ny, nz, rhoa, rhob, ma, mb, prm.dt_inv)
        if prm.visc_limit == VISC_GIZMO_LAB:
            vx, vy, vz = lab_frame_cap(vx, vy, vz, 0.5 * (vxa + vxb), 0.5 * (vya + vyb),
                                       0.5 * (vza + vzb), ma, mb, prm.dt_inv)
        Fx += vx
        Fy += vy
        Fz += vz
    return dm, Fx, Fy, Fz, Ax, Ay, Az, Aabs


@physics
def _pressure_cap(Pa, Pb, dx, dy, dz, rinv, nx, ny, nz, factor):
    """riemann.pressure_cap of the pair from its particle states."""
    return pressure_cap(Pa[2], Pa[3], Pb[2], Pb[3], Pb[4] - Pa[4], Pb[5] - Pa[5],
                        Pb[6] - Pa[6], dx * rinv, dy * rinv, dz * rinv, nx, ny, nz, factor)


@physics
def _scaled_lab_jump(vxa, vya, vza, vxb, vyb, vzb, vx_L, vy_L, vz_L, vx_R, vy_R, vz_R,
                     nx, ny, nz, z_min, switch, threshold):
    """The reconstructed face velocities of a fixed (Eulerian) face with their jump scaled
    by the upwind factor z about their mean, every component (Thornber et al. 2008, eq. 8,
    the finite-volume form of :func:`riemann.scaled_jump_velocities`); z from
    :func:`riemann.upwind_factor` with the normal jump and the pair's normal difference
    (v_b - v_a).n as the sensor.  Unchanged for z = 1 (the defaults)."""
    vnL = vx_L * nx + vy_L * ny + vz_L * nz
    vnR = vx_R * nx + vy_R * ny + vz_R * nz
    dv_pair = (vxb - vxa) * nx + (vyb - vya) * ny + (vzb - vza) * nz
    z = upwind_factor(vnL, vnR, dv_pair, z_min, switch, threshold)
    if z == 1.0:
        return vx_L, vy_L, vz_L, vx_R, vy_R, vz_R
    vx_L, vx_R = scaled_jump_velocities(vx_L, vx_R, z)
    vy_L, vy_R = scaled_jump_velocities(vy_L, vy_R, z)
    vz_L, vz_R = scaled_jump_velocities(vz_L, vz_R, z)
    return vx_L, vy_L, vz_L, vx_R, vy_R, vz_R


@physics
def _face_frame_normal_velocities(vxa, vya, vza, vxb, vyb, vzb, vx_L, vy_L, vz_L, vx_R, vy_R,
                                  vz_R, nx, ny, nz):
    """Normal face velocities (v_L, v_R) in the frame v_f = (v_a + v_b)/2, and the
    first-order normal velocity of a in that frame."""
    vfn = 0.5 * ((vxa + vxb) * nx + (vya + vyb) * ny + (vza + vzb) * nz)
    vL = vx_L * nx + vy_L * ny + vz_L * nz - vfn
    vR = vx_R * nx + vy_R * ny + vz_R * nz - vfn
    dvn = 0.5 * ((vxa - vxb) * nx + (vya - vyb) * ny + (vza - vzb) * nz)
    return vL, vR, dvn


@physics
def _viscous_force(dx, dy, dz, r, rinv, Ja, Jb, dvx, dvy, dvz, eta_f, visc_limit, c_s, Ax, Ay,
                   Az, Aabs, nx, ny, nz, rhoa, rhob, ma, mb, dt_inv):
    """The viscous + SFS face force +tau . A of face viscosity eta_f > 0 (paper eq. 4.2)."""
    if visc_limit == VISC_GIZMO or visc_limit == VISC_GIZMO_LAB:
        return gizmo_viscous_face_force(Ja, Jb, dvx, dvy, dvz, dx, dy, dz, r, rinv, eta_f,
                                        Ax, Ay, Az, Aabs, nx, ny, nz, rhoa, rhob, ma, mb, c_s,
                                        dt_inv)
    return viscous_face_force(Ja, Jb, dvx, dvy, dvz, dx * rinv, dy * rinv, dz * rinv, r,
                              eta_f, Ax, Ay, Az, visc_limit, (1e-8 * c_s) ** 2)


@physics
def eulerian_signal_velocity(vxa, vya, vza, vxb, vyb, vzb, c_s):
    """Signal speed through a fixed face: 2 (c_s + max(|v_a|, |v_b|)), c_s the larger of
    the two sound speeds (advection adds to the sound speed when the particles do not move
    with the flow)."""
    sa = math.sqrt(vxa * vxa + vya * vya + vza * vza)
    sb = math.sqrt(vxb * vxb + vyb * vyb + vzb * vzb)
    return 2.0 * (c_s + max(sa, sb))
