"""Volume-averaged energy and dissipation (paper section 4; METHOD.md section 8)."""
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
    """One row of series.csv for the simulation's current (synchronised) state."""
    st, f = sim.state, sim.fields
    V = float(np.prod(sim.box))
    mom = (st.m[:, None] * st.v).sum(axis=0)
    speed = np.sqrt(np.einsum("ij,ij->i", st.v, st.v))
    return {
        "t": float(sim.t), "step": int(sim.step_count), "dt": float(sim.last_dt),
        "e_v": kinetic_energy(st.m, st.v, V),
        "eps_visc": viscous_dissipation(sim.cfg.fluid.eta, f["vol"], f["J"], V),
        "eps_sfs": sfs_dissipation(f["eta_sfs"], f["vol"], f["J"], V),
        "mass": float(st.m.sum()),
        "momentum_x": float(mom[0]), "momentum_y": float(mom[1]), "momentum_z": float(mom[2]),
        "rho_min": float(f["rho"].min()), "rho_max": float(f["rho"].max()),
        "mach_max": float(speed.max() / sim.cfg.fluid.c_s),
        "kappa_max": float(f["kappa"].max()),
        "h_min": float(st.H.min()), "h_max": float(st.H.max()),
    }
