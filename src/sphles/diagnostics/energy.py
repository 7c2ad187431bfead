"""Volume-averaged energy and dissipation (paper section 4; docs/method.md section 8)."""
import numpy as np


def kinetic_energy(m, v, box_volume):
    """e_v = (1/V_box) sum_i m_i |v_i|^2 / 2."""
    return 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v))) / box_volume


def vorticity_squared(J):
    """|curl v|^2 per particle from the velocity gradients J (N, 9), J[3a+b] = dv_a/dx_b."""
    wx = J[:, 7] - J[:, 5]
    wy = J[:, 2] - J[:, 6]
    wz = J[:, 3] - J[:, 1]
    return wx * wx + wy * wy + wz * wz


def deviatoric_strain_squared(J):
    """2 S_d : S_d per particle, S_d the deviatoric strain rate."""
    G = J.reshape(-1, 3, 3)
    S = 0.5 * (G + np.transpose(G, (0, 2, 1)))
    tr = np.trace(S, axis1=1, axis2=2) / 3.0
    S = S - tr[:, None, None] * np.eye(3)[None]
    return 2.0 * np.einsum("nij,nij->n", S, S)


def viscous_dissipation(eta, vol, J, box_volume):
    """eps_visc = eta <|curl v|^2> (volume average over the particles)."""
    return eta * float(np.sum(vol * vorticity_squared(J))) / box_volume


def sfs_dissipation(eta_sfs, vol, J, box_volume):
    """eps_sfs = <eta_SFS 2 S_d:S_d>, the energy removed by the eddy viscosity."""
    return float(np.sum(vol * eta_sfs * deviatoric_strain_squared(J))) / box_volume


def series_row(sim):
    """One row of series.csv for the simulation's current (synchronised) state, from the
    backend's per-step reduction ``sim.summary`` (no fields are copied to the host)."""
    s = sim.summary
    V = float(np.prod(sim.box))
    return {
        "t": float(sim.t), "step": int(sim.step_count), "dt": float(sim.last_dt),
        "e_v": 0.5 * s["two_e_kin"] / V,
        "eps_visc": sim.cfg.fluid.eta * s["vol_vorticity2"] / V,
        "eps_sfs": s["vol_sfs_dissipation"] / V,
        "mass": s["mass"],
        "momentum_x": s["momentum_x"], "momentum_y": s["momentum_y"],
        "momentum_z": s["momentum_z"],
        "rho_min": s["rho_min"], "rho_max": s["rho_max"],
        "mach_max": s["speed_max"] / sim.cfg.fluid.c_s,
        "kappa_max": s["kappa_max"],
        "h_min": s["h_min"], "h_max": s["h_max"],
    }
