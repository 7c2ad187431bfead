"""Typed run configuration: TOML in and out, validated with errors that name the key.

A configuration has the sections ``[case]``, ``[fluid]``, ``[scheme]``, ``[sfs]`` and
``[run]``.  Every option, its default, its allowed values and its meaning is declared once in
:data:`SCHEMA`; ``sphles run --help-config`` prints that table and ``docs/configuration.md``
is generated from it.

>>> cfg = load_config("examples/taylor_green_paper.toml", overrides=["case.n=16"])
>>> cfg.case.n
16
"""
from __future__ import annotations

import math
import sys
import tomllib
from dataclasses import dataclass, field, fields, make_dataclass
from pathlib import Path
from typing import Any, Callable


class ConfigError(ValueError):
    """Invalid configuration: the message names the key, the value and what is allowed."""


@dataclass(frozen=True)
class Option:
    """One configuration key: its type, default, check and documentation."""
    type: type
    default: Any
    doc: str
    choices: tuple | None = None
    lo: float | None = None          # inclusive lower bound
    hi: float | None = None          # inclusive upper bound
    lo_open: bool = False            # lower bound exclusive
    hi_open: bool = False
    check: Callable[[Any], str | None] | None = None   # returns an error text or None
    legacy: dict | None = None       # old boolean values of a key that became a choice

    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        kind = {int: "an integer", float: "a number", str: "a string", bool: "true or false",
                list: "a list of numbers"}[self.type]
        return kind + (" " + " and ".join(parts) if parts else "")


def _snapshot_list(v):
    for t in v:
        if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t):
            return "every entry must be a finite number"
    return None


CASES = ("taylor_green", "taylor_green_2d", "double_shear_layer", "sound_wave", "uniform",
         "snapshot")
#: The dimension of a case where case.dimension = 0 (auto); cases not named here are 3-D.
CASE_DIMENSION = {"taylor_green_2d": 2, "double_shear_layer": 2}
#: Cases that run in 2-D (natively, or as a thin 3-D box with case.dimension = 3) and in 3-D.
PLANAR_CASES = ("taylor_green_2d", "double_shear_layer", "uniform", "sound_wave", "snapshot")


def _band(v):
    if len(v) != 2 or _snapshot_list(v) is not None or not v[0] < v[1]:
        return "must be a list [low, high] of two finite numbers with low < high"
    return None
SFS_MODELS_BUILTIN = ("none", "sigma", "smagorinsky", "wale", "vreman")

SCHEMA: dict[str, dict[str, Option]] = {
    "case": {
        "name": Option(str, "taylor_green", "initial condition", choices=CASES),
        "n": Option(int, 32, "particles per dimension on the lattice (N = n^3, n^2 in 2-D; "
                    "for the thin 2-D/1-D cases n along the resolved directions)", lo=4,
                    hi=16384),
        "dimension": Option(int, 0, "spatial dimension of the run: 3, or 2 (a planar run: "
                            "two coordinates, the kernels' 2-D normalisations, the 2-D "
                            "neighbour number; docs/method.md section 7b); 0 = the case's own "
                            "(2 for taylor_green_2d and double_shear_layer, a snapshot's own "
                            "for case.name = snapshot, 3 otherwise); 3 "
                            "with a 2-D case runs it as a thin periodic 3-D box of "
                            "case.layers layers", choices=(0, 2, 3)),
        "velocity": Option(float, 1.0, "velocity amplitude V0 of the Taylor-Green vortex",
                           lo=0.0),
        "velocity_offset": Option(list, [0.0, 0.0, 0.0], "uniform velocity added to every "
                                  "particle (Galilean boost)", check=lambda v: None
                                  if len(v) == 3 and _snapshot_list(v) is None
                                  else "must be a list of three numbers"),
        "initial_pressure": Option(str, "tgv", "'tgv': the Taylor-Green pressure field with "
                                   "the density from the EOS; 'uniform': p = p_ref, "
                                   "rho = rho_ref (GIZMO-style start)",
                                   choices=("tgv", "uniform")),
        "layers": Option(int, 8, "particle layers along the thin periodic directions of the "
                         "2-D and 1-D cases (must exceed twice the kernel support)",
                         lo=1, hi=4096),
        "amplitude": Option(float, 1e-3, "relative density amplitude of the sound wave",
                            lo=0.0, hi=0.5),
        "shear_thickness": Option(float, 80.0, "double_shear_layer: the layers' thickness "
                                  "parameter rho_w of u = tanh(rho_w (y - 1/4)) in the unit "
                                  "box (80: the thin layer of Minion & Brown 1997; 30: the "
                                  "thick one)", lo=0.0, lo_open=True),
        "perturbation": Option(float, 0.05, "double_shear_layer: amplitude delta of the "
                               "perturbation v = delta V0 sin x", lo=0.0),
        "jitter": Option(float, 0.0, "random displacement of lattice positions, in units of "
                         "the lattice spacing (uniform in [-jitter/2, jitter/2] per axis); the "
                         "particles keep the velocity and density of their lattice sites",
                         lo=0.0, hi=1.0),
        "seed": Option(int, 1, "random seed for jitter and random fields", lo=0),
        "relax_steps": Option(int, 0, "taylor_green: steps of relaxation of the starting "
                              "arrangement: the fluid at rest on the jittered lattice "
                              "(case.jitter > 0; 1 = a random position per cell) moved by the "
                              "scheme's own forces with damped velocities until its faces "
                              "close, then the vortex sampled at the relaxed positions (masses "
                              "rho V_i, V_i the particle volume of wcmfm, V_box / N of "
                              "delta_plus_sph; no net momentum): a disordered start with no "
                              "lattice to break up (400 at 24^3-32^3; on the CPU, on every "
                              "MPI rank of the run, before it; kept as initial_state.h5 for "
                              "analysis; "
                              "docs/noise_mitigation.md); 0 = the lattice start",
                              lo=0, hi=100000),
        "relax_damping": Option(float, 0.95, "factor on the velocities after every relaxation "
                                "step (case.relax_steps; 0 quenches them)", lo=0.0, hi=1.0,
                                hi_open=True),
        "file": Option(str, "", "HDF5 snapshot in the GIZMO/GADGET layout to start from "
                       "(case.name = \"snapshot\"; needs PartType0/Coordinates, Velocities, "
                       "Masses; uses SmoothingLength and ParticleIDs if present)"),
    },
    "fluid": {
        "rho_ref": Option(float, 1.0, "reference density rho_ref of the EOS", lo=0.0,
                          lo_open=True),
        "c_s": Option(float, 5.0, "speed of sound c_s", lo=0.0, lo_open=True),
        "p_ref": Option(float, 6.25, "reference pressure p_ref (a noise-control knob in "
                        "MFM; the paper uses rho_ref c_s^2 / 4)", lo=0.0),
        "eta": Option(float, 1e-4, "dynamic viscosity eta (Re = rho V0 L / eta)", lo=0.0),
        "gamma": Option(float, 1.0, "exponent of the barotropic EOS: 1 is the paper's linear "
                        "p = p_ref + c_s^2 (rho - rho_ref); otherwise the Tait form p = p_ref "
                        "+ (rho_ref c_s^2/gamma)((rho/rho_ref)^gamma - 1), sound speed "
                        "c_s (rho/rho_ref)^((gamma-1)/2) (p_ref = rho_ref c_s^2/gamma: the "
                        "polytrope K rho^gamma, e.g. GIZMO's 6.25 rho^4)", lo=0.0,
                        lo_open=True, hi=10.0),
    },
    "scheme": {
        "method": Option(str, "wcmfm", "the scheme: wcmfm (the paper's meshless finite-mass "
                         "method, as GIZMO's MFM) or delta_plus_sph (weakly compressible SPH "
                         "with density diffusion and particle shifting, Sun et al. 2017; "
                         "docs/method.md section 6d)", choices=("wcmfm", "delta_plus_sph")),
        "kernel": Option(str, "wendland_c4", "smoothing kernel",
                         choices=("cubic_spline", "quintic_spline", "wendland_c2",
                                  "wendland_c4", "wendland_c6")),
        "n_ngb": Option(float, 0.0, "effective neighbour number N_ngb = (4 pi/3) H^3 n (pi "
                        "H^2 n in 2-D); 0 = 128 in 3-D; in 2-D 30.70 for wcmfm (its "
                        "counterpart by the kernel's support, pi (96/pi)^(2/3): the same H "
                        "= 3.13 lattice spacings) and 50.27 for delta_plus_sph (pi 4^2: H = "
                        "4 spacings, the 2-D delta-SPH support; at 30.70 its vortex error "
                        "grows with resolution, docs/notebook/planar.md); allowed range "
                        "depends on the kernel and the dimension",
                        lo=0, hi=2000),
        "h_tolerance": Option(float, 0.0, "wcmfm: tolerance of the H solve on |N_eff - "
                              "N_ngb| (GIZMO's MaxNumNgbDeviation); an H that meets it is "
                              "kept from the last step; 0 = max(0.05, N_ngb/640), 0.2 at "
                              "N_ngb = 128 (the paper's); delta_plus_sph keeps H fixed and "
                              "takes 0 only", lo=0.0, hi=10.0),
        "courant": Option(float, 0.4, "Courant factor C of the time step", lo=0.0, hi=1.0,
                          lo_open=True),
        "slope_limiter_tolerance": Option(int, 1, "0 = most conservative, 1 = default, "
                                          "2 = aggressive (GIZMO's SLOPE_LIMITER_TOLERANCE)",
                                          choices=(0, 1, 2)),
        "riemann": Option(str, "hllc", "interface solver: HLLC or Kurganov-Tadmor",
                          choices=("hllc", "kt")),
        "star_pressure": Option(str, "sphles", "wcmfm, Lagrangian HLLC: how the face's star "
                                "pressure p* is found: sphles (HLLC with the larger particle "
                                "sound speed, kept up to 1.4 p_max, p_max = 1.1 max(p + rho "
                                "w^2) of the approach speed w) or gizmo (GIZMO's: the face "
                                "states' sound speeds, and an HLLC p* above p_max replaced by "
                                "the Roe-bounded HLLC p*, then the linearised p*, each kept if "
                                "<= p_max, else the exact barotropic p*; docs/method.md "
                                "section 4, docs/gizmo_parity.md); above 1.4 p_max both retry "
                                "with the particle states", choices=("sphles", "gizmo")),
        "frame": Option(str, "lagrangian", "particles move with the flow (lagrangian) or "
                        "stay fixed (eulerian)", choices=("lagrangian", "eulerian")),
        "viscosity_average": Option(str, "harmonic", "face combination of the particles' "
                                    "viscosities: harmonic mean of eta + eta_SFS (GIZMO's, the "
                                    "paper's) or arithmetic (eta + mean eta_SFS)",
                                    choices=("arithmetic", "harmonic")),
        "viscous_limiter": Option(str, "gizmo", "viscous pair force: gizmo (GIZMO's: mean face "
                                  "gradient, HLL-type and work limiters), energy (two-point "
                                  "corrected face gradient; the part of the force that would "
                                  "raise the pair's relative velocity is dropped) or none "
                                  "(two-point corrected, unlimited); gizmo_lab: gizmo and "
                                  "GIZMO's lab-frame cap |F.u| <= (m_i + m_j) |u|^2 / (4 dt) "
                                  "of the face velocity u = (v_i + v_j)/2 (not Galilean "
                                  "invariant; docs/gizmo_parity.md); true/false of older "
                                  "configurations mean energy/none",
                                  choices=("gizmo", "energy", "none", "gizmo_lab"),
                                  legacy={True: "energy", False: "none"}),
        "viscous_operator": Option(str, "auto", "delta_plus_sph's viscous term: auto (the "
                                   "method's own: monaghan_cleary), monaghan_cleary (K V_i "
                                   "sum_j mu_ij (v_ij . x_ij / r^2) grad W V_j, K = 10, the "
                                   "literature's) or stress (V_i sum_j V_j (tau_i + tau_j) . "
                                   "grad W, tau = mu (J + J^T - 2/3 tr J) from the renormalised "
                                   "velocity gradient: no lattice factor) or stress_residual "
                                   "(stress plus the Monaghan-Cleary sum on u_j - u_i less "
                                   "(J_i + J_j)/2 . x_ij, which damps particle-scale modes; "
                                   "docs/method.md section 6d); wcmfm takes auto only",
                                   choices=("auto", "monaghan_cleary", "stress",
                                            "stress_residual")),
        "upwind_scale": Option(float, 1.0, "z in [0, 1]: scales the reconstructed velocity jump "
                               "of the face's Riemann problem, i.e. the O(rho c_s) upwind "
                               "dissipation (Thornber et al. 2008; docs/method.md section 4; "
                               "the face-frame normal jump in the Lagrangian frame, every "
                               "component in the Eulerian); 1 = HLLC as in GIZMO and the paper",
                               lo=0.0, hi=1.0),
        "upwind_switch": Option(str, "none", "local switch of the upwind scale: none "
                                "(upwind_scale everywhere) or jump (full upwinding where the "
                                "face's reconstructed velocity jump is as large as the pair's "
                                "velocity difference, i.e. particle noise; upwind_scale is "
                                "the floor elsewhere)", choices=("none", "jump")),
        "upwind_threshold": Option(float, 1.0, "jump switch: the ratio theta (face jump / "
                                   "pair difference) at which the face gets the full upwind "
                                   "term (z = min(1, max(upwind_scale, theta / threshold)); "
                                   "above 1 the switch never gives full upwinding at a "
                                   "monotone face)",
                                   lo=0.0, lo_open=True, hi=10.0),
        "velocity_reconstruction": Option(str, "invariant", "wcmfm's pairwise limiter of the "
                                          "reconstructed face velocities: invariant (no "
                                          "sign preservation: Galilean invariant) or gizmo "
                                          "(each lab-frame component kept from crossing zero "
                                          "where both particles' values have one sign, as "
                                          "GIZMO's face reconstruction does for every "
                                          "quantity; not Galilean invariant; "
                                          "docs/gizmo_parity.md)",
                                          choices=("invariant", "gizmo")),
        "flux_pressure": Option(str, "auto", "pressure in the momentum flux: auto (the "
                                "method's own: absolute for wcmfm, relative for "
                                "delta_plus_sph), absolute (p*, as GIZMO) or relative (p* - "
                                "p_ref: removes the force p_ref sum_j A_ij of faces that do "
                                "not close, in delta_plus_sph p_ref sum_j grad W V_j; the same "
                                "in the continuum)", choices=("auto", "absolute", "relative")),
        "shifting": Option(str, "auto", "particle shifting: auto (the method's own: none for "
                           "wcmfm, as the paper; delta_plus for delta_plus_sph), none, lind "
                           "(Fickian, Lind et al. 2012), delta_plus (with the anti-clustering "
                           "term, Sun et al. 2017) or closure (driven by the one-sided "
                           "face-closure vector, sphles' own); in wcmfm (noise mitigation "
                           "beyond the paper, docs/method.md section 6c) particles then move "
                           "with v + du and the faces carry the mass and momentum that the "
                           "shift moves across them (ALE); delta_plus_sph takes none or "
                           "delta_plus (section 6d)",
                           choices=("auto", "none", "lind", "delta_plus", "closure")),
        "shifting_coefficient": Option(float, -1.0, "A of du = -A H U_ref g (g the law's "
                                       "concentration gradient); negative: the law's default "
                                       "(wcmfm: lind 0.5, delta_plus 0.25, closure 0.25, the "
                                       "largest stable on a jittered lattice, "
                                       "docs/noise_mitigation.md; delta_plus_sph: 8, four "
                                       "times Sun et al. 2017's as measured best, "
                                       "docs/results.md)",
                                       hi=100.0),
        "shifting_velocity": Option(float, -1.0, "U_ref of the shifting velocity; negative: "
                                    "case.velocity", hi=1e6),
        "shift_correction": Option(bool, False, "delta_plus_sph: add the rates that a "
                                   "particle shifted off its material path by du misses, "
                                   "(du . grad) v to dv/dt and du . grad rho to drho/dt, with "
                                   "the renormalised gradients (the Taylor correction of Xu et "
                                   "al. 2009 and Lind et al. 2012 as a rate; beyond the "
                                   "delta+-SPH of Sun et al. 2017, which has none; conserves "
                                   "mass, not momentum exactly: docs/method.md section 6d); "
                                   "false: none (wcmfm's ALE frame carries the shift in its "
                                   "fluxes and takes false only)"),
        "pressure_gradient": Option(str, "auto", "delta_plus_sph's pressure force: auto (the "
                                    "method's own: sph), sph (-V_i sum_j (p_i + p_j - 2 p_0) "
                                    "grad W V_j, Sun et al. 2017: momentum-conserving, exact "
                                    "for a constant p only on a regular arrangement) or "
                                    "renormalised (-V_i c(rho_i)^2 <grad rho>_i^L with the "
                                    "renormalisation pass's L_i: exact for a linear pressure "
                                    "on any arrangement, momentum not conserved exactly; "
                                    "docs/method.md section 6d); wcmfm takes auto only",
                                    choices=("auto", "sph", "renormalised")),
        "divergence": Option(str, "auto", "delta_plus_sph's velocity divergence in the "
                             "continuity equation: auto (sph), sph (sum_j (u_j - u_i) . "
                             "grad W V_j) or renormalised (tr J_i of the renormalised "
                             "velocity gradient: exact for a linear velocity on any "
                             "arrangement; mass is conserved either way, it is carried by "
                             "the particles); wcmfm takes auto only",
                             choices=("auto", "sph", "renormalised")),
        "stress_divergence": Option(str, "auto", "delta_plus_sph's divergence of the viscous "
                                    "stress of viscous_operator = stress / stress_residual: "
                                    "auto (sph), sph (V_i sum_j (tau_i + tau_j) . grad W V_j: "
                                    "momentum-conserving, but its factor on a regular "
                                    "lattice is the kernel's lattice moment, 0.9954 at "
                                    "N_ngb = 128, at every resolution) or renormalised (V_i "
                                    "sum_j (tau_j - tau_i) . L_i grad W V_j: exact for a "
                                    "linear stress on any arrangement, momentum not "
                                    "conserved exactly; docs/method.md section 6d); wcmfm "
                                    "takes auto only",
                                    choices=("auto", "sph", "renormalised")),
        "shifting_remap": Option(str, "linear", "state of the mass a shifted face sweeps: "
                                 "linear (the donor particle's limited linear reconstruction "
                                 "at the face midpoint, second order) or donor (its particle "
                                 "values, first order: more dissipative)",
                                 choices=("linear", "donor")),
        "density_diffusion": Option(float, -1.0, "delta of the density diffusion (Molteni & "
                                    "Colagrossi 2009, Antuono et al. 2010 with the gradient "
                                    "correction: a linear density is not diffused; 0.1 in the "
                                    "literature; 0 = off); negative: the method's default "
                                    "(wcmfm: 0, the paper; delta_plus_sph: 0.1). In wcmfm "
                                    "a mass exchange over the faces; in the Eulerian frame it "
                                    "also shortens the time step (its stability limit, "
                                    "docs/method.md section 6c)", lo=-1.0,
                                    hi=10.0),
        "neighbour_skin": Option(float, 0.12, "relative margin of the neighbour-list radius "
                                 "over H: the list (and the particles' cell order) is rebuilt "
                                 "when motion or growth of H uses up the margin", lo=0.01,
                                 hi=1.0),
    },
    "sfs": {
        "model": Option(str, "none", "explicit subfilter-stress model: none; the pointwise "
                        "eddy viscosities sigma, smagorinsky, wale, vreman; the models with "
                        "passes of their own (docs/sfs_models.md) high_pass_sigma (sigma of "
                        "the small scales, acting on them only), lagrangian_dynamic "
                        "(Germano-identity Smagorinsky averaged along the particle paths), "
                        "delta_les (delta-LES-SPH, delta_plus_sph only), noise_drag (a pair "
                        "drag on the velocity residual of the linear field); or a registered "
                        "name"),
        "filter_width": Option(float, 0.0, "filter width Delta in units of the kernel "
                               "diameter D_K = 2H (0 switches the model off; the paper uses "
                               "0, 1/2, 1, 2)", lo=0.0, hi=10.0),
        "constant": Option(float, -1.0, "model constant (C_sigma, C_s, C_w, c, theta, C); "
                           "negative: the model's published default (sigma 1.35, smagorinsky "
                           "0.17, wale 0.5, vreman 0.07, high_pass_sigma 1.35, "
                           "lagrangian_dynamic 1.5 = theta of its relaxation time, delta_les "
                           "0.12 = C_s, noise_drag 1.0 = C of its rate)"),
        "plugin": Option(str, "", "Python module imported before the run to register your own "
                         "models (see sphles.sfs)"),
    },
    "run": {
        "t_end": Option(float, 20.0, "end time", lo=0.0, lo_open=True),
        "output_dir": Option(str, "runs/taylor_green", "directory for series, snapshots, "
                             "config"),
        "snapshot_times": Option(list, [], "times at which HDF5 snapshots are written (one is "
                                 "always written at the end; times beyond t_end are dropped "
                                 "with a warning)", check=_snapshot_list),
        "backend": Option(str, "cpu", "compute backend: cpu (numba threads) or cuda (one NVIDIA "
                          "GPU through numba-cuda; pip install -e .[cuda]; under "
                          "NUMBA_ENABLE_CUDASIM=1 the CUDA simulator runs it on the CPU)",
                          choices=("cpu", "cuda")),
        "precision": Option(str, "float64", "floating-point precision of particle arrays",
                            choices=("float64", "float32")),
        "series_interval": Option(int, 1, "write a row of series.csv every this many steps",
                                  lo=1),
        "progress_interval": Option(float, 10.0, "seconds between progress lines (0: every "
                                    "step)", lo=0.0),
        "max_steps": Option(int, 0, "stop after this many steps (0: no limit)", lo=0),
        "threads": Option(int, 0, "CPU threads (0: all available; under MPI: the node's "
                                  "cores shared among its ranks)", lo=0),
        "checkpoint_interval": Option(float, 1800.0, "wall-clock seconds between checkpoints "
                                      "(0: only at the end and on SIGTERM/SIGINT)", lo=0.0),
        "density_band": Option(list, [0.5, 2.0], "stop the run if a density leaves "
                               "[low, high] x rho_ref", check=_band),
        "pressure_band": Option(list, [], "stop the run if a pressure leaves [low, high] "
                                "(empty: no check)",
                                check=lambda v: None if not v else _band(v)),
        "dt_fixed": Option(float, 0.0, "a fixed time step for every step (0: the stable "
                           "step of scheme.courant, recomputed each step); the last step "
                           "before an output time or t_end is shortened to land on it; a step "
                           "longer than the stable one is warned about once and counted, not "
                           "refused (to run at another code's step, e.g. GIZMO's 10/1024: "
                           "docs/gizmo_parity.md)", lo=0.0),
        "dt_collapse": Option(float, 1e-6, "stop the run if dt falls below this fraction of "
                              "the initial dt", lo=0.0, hi=1.0),
    },
}


def _section_class(name, options):
    def spec(k, o):
        if isinstance(o.default, list):
            return k, o.type, field(default_factory=lambda d=o.default: list(d))
        return k, o.type, field(default=o.default)
    return make_dataclass(name.capitalize() + "Config", [spec(k, o) for k, o in options.items()])


SECTION_CLASSES = {name: _section_class(name, opts) for name, opts in SCHEMA.items()}


@dataclass
class Config:
    """A validated run configuration (one attribute per section)."""
    case: Any = field(default_factory=SECTION_CLASSES["case"])
    fluid: Any = field(default_factory=SECTION_CLASSES["fluid"])
    scheme: Any = field(default_factory=SECTION_CLASSES["scheme"])
    sfs: Any = field(default_factory=SECTION_CLASSES["sfs"])
    run: Any = field(default_factory=SECTION_CLASSES["run"])

    def to_dict(self) -> dict:
        return {s: {f.name: getattr(getattr(self, s), f.name) for f in fields(getattr(self, s))}
                for s in SCHEMA}

    def to_toml(self) -> str:
        return dumps_toml(self.to_dict())

    def replace(self, overrides) -> "Config":
        """A new validated Config with ``section.key=value`` overrides applied."""
        d = self.to_dict()
        for sec, key in getattr(self, "_auto", ()):     # resolved afresh (_resolve_auto)
            d[sec][key] = SCHEMA[sec][key].default
        for item in overrides:
            _apply_override(d, item)
        return from_dict(d)


def _coerce(section, key, opt: Option, value):
    where = f"{section}.{key}"
    if opt.type is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} = {value!r}: expected {opt.allowed()}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where} = {value!r}: expected a finite number")
    elif opt.type is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} = {value!r}: expected {opt.allowed()}")
    elif opt.type is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: expected true or false")
    elif opt.type is str:
        if isinstance(value, bool) and opt.legacy is not None:
            value = opt.legacy[value]
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r}: expected {opt.allowed()}")
    elif opt.type is list:
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {value!r}: expected {opt.allowed()}")
        value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                 for v in value]
    if opt.choices is not None and value not in opt.choices:
        raise ConfigError(f"{where} = {value!r}: expected {opt.allowed()}")
    if opt.lo is not None and (value < opt.lo or (opt.lo_open and value == opt.lo)):
        raise ConfigError(f"{where} = {value!r}: expected {opt.allowed()}")
    if opt.hi is not None and (value > opt.hi or (opt.hi_open and value == opt.hi)):
        raise ConfigError(f"{where} = {value!r}: expected {opt.allowed()}")
    if opt.check is not None:
        msg = opt.check(value)
        if msg:
            raise ConfigError(f"{where} = {value!r}: {msg}")
    return value


def from_dict(data: dict) -> Config:
    """Validate a nested dict (as parsed from TOML) into a :class:`Config`."""
    if not isinstance(data, dict):
        raise ConfigError("configuration must be a table of sections")
    sections = {}
    for sname, sdata in data.items():
        if sname not in SCHEMA:
            raise ConfigError(f"unknown section [{sname}]; allowed: "
                              + ", ".join(f"[{s}]" for s in SCHEMA))
        if not isinstance(sdata, dict):
            raise ConfigError(f"[{sname}] must be a table, got {sdata!r}")
        for key in sdata:
            if key not in SCHEMA[sname]:
                raise ConfigError(f"unknown key {sname}.{key}; allowed in [{sname}]: "
                                  + ", ".join(SCHEMA[sname]))
    for sname, opts in SCHEMA.items():
        sdata = data.get(sname, {})
        values = {k: _coerce(sname, k, o, sdata[k]) if k in sdata else
                  (list(o.default) if isinstance(o.default, list) else o.default)
                  for k, o in opts.items()}
        sections[sname] = SECTION_CLASSES[sname](**values)
    cfg = Config(**sections)
    _cross_checks(cfg)
    return cfg


#: N_ngb of scheme.n_ngb = 0 in 3-D
DEFAULT_N_NGB = 128.0
#: delta+-SPH's H in lattice spacings in 2-D (planar_n_ngb)
DELTA_PLUS_PLANAR_H = 4.0


def planar_n_ngb(method):
    """scheme.n_ngb = 0 in 2-D (docs/method.md section 7b), to 4 decimals: WCMFM's is the
    counterpart of 128 by the kernel's support (kernels.planar_neighbour_number: the same
    H = 3.126 dx, 30.7065); delta+-SPH's pi 4^2 = 50.2655 (H = 4 dx, the support 2h, h = 2
    dx, of the 2-D delta-SPH literature), because at 30.70 its 2-D vortex error grows with
    resolution (4.3 % at 50^2, 27 % at 200^2; docs/notebook/planar.md)."""
    from .kernels import planar_neighbour_number
    if method == "delta_plus_sph":
        return round(math.pi * DELTA_PLUS_PLANAR_H ** 2, 4)
    return round(planar_neighbour_number(DEFAULT_N_NGB), 4)


def case_dimension(name, file=""):
    """The dimension of case.dimension = 0 for the case ``name``: CASE_DIMENSION's, a
    snapshot start's file's (3 where the file cannot be read: the start reports that error
    itself), else 3."""
    if name == "snapshot":
        try:
            from .io.snapshots import file_dimension
            return file_dimension(file)
        except (OSError, KeyError, ValueError, ImportError):
            return 3
    return CASE_DIMENSION.get(name, 3)


def _resolve_auto(cfg: Config):
    """Fill in the automatic values (case.dimension = 0, scheme.n_ngb = 0) in place, so that
    every reader sees the number the run uses; the names resolved are kept in
    ``cfg._auto`` (Config.replace resolves them afresh)."""
    auto = set()
    if cfg.case.dimension == 0:
        cfg.case.dimension = case_dimension(cfg.case.name, cfg.case.file)
        auto.add(("case", "dimension"))
    if cfg.scheme.n_ngb == 0.0:
        cfg.scheme.n_ngb = (planar_n_ngb(cfg.scheme.method) if cfg.case.dimension == 2
                            else DEFAULT_N_NGB)
        auto.add(("scheme", "n_ngb"))
    cfg._auto = frozenset(auto)


def _cross_checks(cfg: Config):
    from .kernels import neighbour_number_range
    _resolve_auto(cfg)
    dim = cfg.case.dimension
    if dim == 2 and cfg.case.name not in PLANAR_CASES:
        raise ConfigError(f"case.dimension = 2: case {cfg.case.name!r} is three-dimensional; "
                          f"the cases that run in 2-D: {', '.join(PLANAR_CASES)}")
    if cfg.case.name == "double_shear_layer" and dim != 2:
        raise ConfigError("case.dimension = 3: the double_shear_layer case is planar (2 or 0)")
    lo, hi = neighbour_number_range(cfg.scheme.kernel, dim)
    if not lo <= cfg.scheme.n_ngb <= hi:
        raise ConfigError(f"scheme.n_ngb = {cfg.scheme.n_ngb:g}: expected a number in "
                          f"[{lo}, {hi}] for kernel {cfg.scheme.kernel!r} in {dim}-D (or 0: "
                          f"the default of the dimension)")
    if cfg.case.relax_steps > 0:
        if cfg.case.name != "taylor_green":
            raise ConfigError(f"case.relax_steps = {cfg.case.relax_steps}: only the "
                              f"taylor_green case relaxes its start (case.name = "
                              f"{cfg.case.name!r})")
        if not cfg.case.jitter > 0.0:
            raise ConfigError(f"case.relax_steps = {cfg.case.relax_steps} relaxes a disordered "
                              f"start: set case.jitter > 0 (1 = a random position per lattice "
                              f"cell; the lattice itself has nothing to relax)")
    if cfg.case.name == "snapshot" and not cfg.case.file:
        raise ConfigError("case.file = '': case.name = \"snapshot\" needs the path of an HDF5 "
                          "snapshot")
    for t in cfg.run.snapshot_times:
        if t < 0.0:
            raise ConfigError(f"run.snapshot_times = {cfg.run.snapshot_times!r}: every time "
                              f"must be >= 0")
    late = [t for t in cfg.run.snapshot_times if t > cfg.run.t_end]
    if late:
        # Shortening a run (--set run.t_end=...) is the most common override: the example
        # files' later output times are dropped, not an error.
        cfg.run.snapshot_times = [t for t in cfg.run.snapshot_times if t <= cfg.run.t_end]
        print(f"sphles: warning: run.snapshot_times {', '.join(f'{t:g}' for t in late)} "
              f"beyond run.t_end = {cfg.run.t_end:g} dropped", file=sys.stderr)
    from .sfs import get_model, load_plugin, model_names
    sc = cfg.scheme
    if sc.method == "delta_plus_sph":
        if sc.star_pressure != "sphles":
            raise ConfigError(f"scheme.star_pressure = {sc.star_pressure!r}: "
                              "delta_plus_sph solves no Riemann problem; leave it 'sphles'")
        if sc.h_tolerance != 0:
            raise ConfigError(f"scheme.h_tolerance = {sc.h_tolerance:g}: delta_plus_sph keeps "
                              "H fixed (it has no H solve); leave it at 0")
        if sc.shifting not in ("auto", "none", "delta_plus"):
            raise ConfigError(f"scheme.shifting = {sc.shifting!r}: delta_plus_sph takes "
                              "'auto', 'none' or 'delta_plus'")
        if sc.frame != "lagrangian":
            raise ConfigError(f"scheme.frame = {sc.frame!r}: delta_plus_sph is Lagrangian")
        if sc.stress_divergence == "renormalised" and sc.viscous_operator not in (
                "stress", "stress_residual"):
            raise ConfigError("scheme.stress_divergence = \"renormalised\" needs "
                              "scheme.viscous_operator = \"stress\" or \"stress_residual\" "
                              "(the Monaghan-Cleary term has no stress to take the "
                              "divergence of)")
    elif sc.shift_correction:
        raise ConfigError("scheme.shift_correction = true is delta_plus_sph's (wcmfm's ALE "
                          "frame carries the shift in its face fluxes)")
    elif sc.pressure_gradient != "auto" or sc.divergence != "auto":
        raise ConfigError("scheme.pressure_gradient and scheme.divergence are delta_plus_sph's "
                          "(wcmfm's pressure force is the Riemann solver's p* A_ij)")
    elif sc.stress_divergence != "auto":
        raise ConfigError("scheme.stress_divergence is delta_plus_sph's (wcmfm's viscous "
                          "flux is set by scheme.viscous_limiter)")
    elif sc.viscous_operator != "auto":
        raise ConfigError(f"scheme.viscous_operator = {sc.viscous_operator!r} is "
                          "delta_plus_sph's (wcmfm's viscous flux is set by "
                          "scheme.viscous_limiter)")
    elif cfg.scheme.shifting not in ("auto", "none") and cfg.scheme.frame == "eulerian":
        raise ConfigError(f"scheme.shifting = {cfg.scheme.shifting!r} needs scheme.frame = "
                          "\"lagrangian\": particles of the Eulerian frame do not move")
    if cfg.sfs.plugin:
        try:
            load_plugin(cfg.sfs.plugin)
        except ImportError as e:
            raise ConfigError(f"sfs.plugin = {cfg.sfs.plugin!r}: cannot import ({e})") from None
    if cfg.sfs.model not in model_names():
        raise ConfigError(f"sfs.model = {cfg.sfs.model!r}: expected one of "
                          + ", ".join(repr(m) for m in model_names()))
    model = get_model(cfg.sfs.model)
    if model is not None and dim not in model.dimensions:
        raise ConfigError(f"sfs.model = {cfg.sfs.model!r} is not defined in {dim}-D: "
                          f"{model.planar_note or 'its dimensions are ' + str(model.dimensions)}")
    if dim == 2 and cfg.case.velocity_offset[2] != 0.0:
        raise ConfigError(f"case.velocity_offset = {cfg.case.velocity_offset!r}: a planar run "
                          f"(case.dimension = 2) has no z velocity; set its third entry to 0")
    if model is not None and model.schemes and sc.method not in model.schemes:
        raise ConfigError(f"sfs.model = {cfg.sfs.model!r} is defined for "
                          f"{', '.join(model.schemes)} only, not scheme.method = "
                          f"{sc.method!r}")


def parse_value(text: str):
    """Parse the right-hand side of ``--set key=value`` as a TOML value; a bare word that
    is not valid TOML is taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and all(ch.isalnum() or ch in "_-./" for ch in text):
            return text
        raise ConfigError(f"cannot parse value {text!r} (use TOML syntax: 1.5, \"name\", "
                          "[0.0, 6.0], true)") from None


def _apply_override(d: dict, item: str):
    if "=" not in item:
        raise ConfigError(f"override {item!r}: expected section.key=value")
    key, text = item.split("=", 1)
    key = key.strip()
    if key.count(".") != 1:
        raise ConfigError(f"override {item!r}: expected section.key=value")
    sname, k = key.split(".")
    d.setdefault(sname, {})[k] = parse_value(text.strip())


def load_config(path=None, overrides=()) -> Config:
    """Read and validate a TOML file (or the defaults if ``path`` is None), then apply
    ``section.key=value`` overrides."""
    data: dict = {}
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as e:
            raise ConfigError(f"cannot read configuration {str(p)!r}: {e.strerror}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{p}: malformed TOML: {e}") from None
    for item in overrides:
        _apply_override(data, item)
    return from_dict(data)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def dumps_toml(d: dict) -> str:
    """Write a two-level dict of scalars and lists as TOML."""
    out = []
    for sname, sdata in d.items():
        out.append(f"[{sname}]")
        for k, v in sdata.items():
            out.append(f"{k} = {_toml_value(v)}")
        out.append("")
    return "\n".join(out)


def schema_markdown() -> str:
    """The option table as Markdown (used for docs/configuration.md and --help-config)."""
    lines = ["# Configuration reference", "",
             "Generated from `sphles.config.SCHEMA`. Every key is optional; unknown keys and "
             "out-of-range values are errors that name the key.", ""]
    for sname, opts in SCHEMA.items():
        lines += [f"## [{sname}]", "", "| key | default | allowed | meaning |",
                  "|---|---|---|---|"]
        for k, o in opts.items():
            lines.append(f"| `{k}` | `{_toml_value(o.default)}` | {o.allowed()} | {o.doc} |")
        lines.append("")
    return "\n".join(lines)
