"""Volume-averaged energy and dissipation (paper section 4; docs/method.md section 8).

In a planar run (case.dimension = 2) the box is (L_x, L_y, 1) and the masses are rho times
an area, so V_box = prod(box) is the area A and every average here is per unit area:
e_v = (1/A) sum_i m_i |v_i|^2 / 2.  The vorticity of a planar run has only its z component
(the velocity gradient's z row and column vanish), so eps_visc = eta <|omega|^2> =
eta <omega_z^2>, which for incompressible periodic flow equals -de_v/dt in 2-D as in 3-D
(int |grad u|^2 = int |omega|^2 for a solenoidal periodic field in any dimension).
"""
import numpy as np

from ..parallel import global_median


def kinetic_energy(m, v, box_volume):
    """e_v = (1/V_box) sum_i m_i |v_i|^2 / 2 (V_box the area in 2-D)."""
    return 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v))) / box_volume


def series_row(sim):
    """One row of series.csv for the simulation's current (synchronised) state, from the
    backend's per-step reduction ``sim.summary`` (no fields are copied to the host)."""
    s = sim.summary
    V = float(np.prod(sim.box))
    e_v = 0.5 * s["two_e_kin"] / V
    e_int = s["internal_energy"] / V
    closure = sim.host("closure")[0]
    return {
        "t": float(sim.t), "step": int(sim.step_count), "dt": float(sim.last_dt),
        "e_v": e_v,
        "eps_visc": sim.cfg.fluid.eta * s["vol_vorticity2"] / V,
        "eps_sfs": s["vol_sfs_dissipation"] / V,
        "mass": s["mass"],
        "momentum_x": s["momentum_x"], "momentum_y": s["momentum_y"],
        "momentum_z": s["momentum_z"],
        "rho_min": s["rho_min"], "rho_max": s["rho_max"],
        "mach_max": s["speed_max"] / sim.cfg.fluid.c_s,
        "kappa_max": s["kappa_max"],
        "h_min": s["h_min"], "h_max": s["h_max"],
        # energy budget (docs/diagnostics.md): barotropic internal energy, total, the
        # particles' volume against the box, and the face closure error
        "e_int": e_int, "e_tot": e_v + e_int, "volume_ratio": s["volume"] / V,
        "closure_median": global_median(sim.comm, closure),
        "closure_max": s["closure_max"],
    }
