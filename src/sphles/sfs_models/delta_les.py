"""delta-LES-SPH (Di Mascio, Antuono, Colagrossi & Marrone 2017, Phys. Fluids 29, 035102;
Antuono, Marrone, Di Mascio & Colagrossi 2021, Phys. Fluids 33, 015102): the SPH community's
own LES closure, for delta+-SPH (docs/method.md section 5b; docs/sfs_models.md).

- momentum: the Smagorinsky viscosity nu_t = (C_s Delta)^2 |S| through the scheme's own
  Monaghan-Cleary viscous term (eta_sfs = rho nu_t; the pointwise Smagorinsky function);
- continuity: the artificial delta term's coefficient delta h c_0 becomes a turbulent
  diffusivity, nu_delta,i = (C_delta / C_s)^2 nu_t,i, per pair its harmonic mean
  delta_ij = 2 nu_i nu_j / (nu_i + nu_j):

      drho_i/dt += sum_j delta_ij psi_ij . grad_i W_ij V_j,
      psi_ij = 2 (rho_j - rho_i) x_ij / r_ij^2 - (<grad rho>_i^L + <grad rho>_j^L),

  the delta+-SPH density-diffusion operator (docs/method.md section 6d) with the turbulent
  coefficient.  Run it with scheme.density_diffusion = 0 for the model as published (the
  turbulent term replaces the artificial one); with the default delta = 0.1 both act.

Constants: C_s = 0.12 and C_delta = 1.5 are the values sphles' authors read in Antuono et al.
(2021) (not re-checked against the paper in this repository: treat them as the model's
defaults, ``[sfs] constant`` sets C_s and ``C_DELTA`` the ratio's numerator).  The filter
length: Delta = 2 f H (f = ``[sfs] filter_width``; their l is the kernel's support at f = 1).
The MFM form of the turbulent density diffusion (through WCMFM's mass exchange,
schemes/wcmfm/mitigation.py) is not built: the model is refused for wcmfm.
"""
import math

from ..engine import GATHER, Pass
from ..jit import physics
from ..kernels import kernel_w_f_inv
from ..physics.sfs import smagorinsky_viscosity
from .filters import model_spec

#: C_delta of the turbulent density diffusion (module docstring)
C_DELTA = 1.5


@physics
def density_init(ins, i, prm):
    return 0.0


@physics(inline="always")
def density_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    """delta_ij psi_ij . grad_i W_ij V_j (H_ij the mean support, as delta+-SPH's rates)."""
    x, H, vol, rho, grho, eta_sfs = ins
    if r2 <= 0.0:
        return acc
    _, G = kernel_w_f_inv(kid, math.sqrt(r2), 2.0 / (H[i] + H[j]))
    if G == 0.0:
        return acc
    ratio = (C_DELTA / prm.sfs_constant) ** 2
    ni = ratio * eta_sfs[i] / rho[i]
    nj = ratio * eta_sfs[j] / rho[j]
    if not (ni + nj > 0.0):
        return acc
    dij = 2.0 * ni * nj / (ni + nj)
    psi = 2.0 * (rho[j] - rho[i]) * G - ((grho[i, 0] + grho[j, 0]) * dx
                                         + (grho[i, 1] + grho[j, 1]) * dy
                                         + (grho[i, 2] + grho[j, 2]) * dz) * G
    return acc + dij * psi * vol[j]


@physics
def density_finish(acc, ins, outs, i, prm):
    (drho,) = outs
    drho[i] += acc


PASSES = (
    Pass("turbulent_density_diffusion", ("x", "H", "vol", "rho", "grad_rho", "eta_sfs"),
         ("drho",), shape=GATHER,
         neighbour_reads=("x", "H", "vol", "rho", "grad_rho", "eta_sfs"), init=density_init,
         pair=density_pair, finish=density_finish, timer="sfs"),
)

#: The model's registration (sphles.sfs.register_sfs_model, which sphles.sfs calls: the
#: models do not import sphles.sfs, so that the registry and they form no import circle).
MODEL = model_spec(
    "delta_les", 0.12,
    "delta-LES-SPH (Di Mascio et al. 2017; Antuono et al. 2021): Smagorinsky (C_s) and a "
    "turbulent density diffusion (C_delta = 1.5) for delta+-SPH; docs/method.md section 5b",
    function=smagorinsky_viscosity, passes=PASSES, forces=("turbulent_density_diffusion",),
    schemes=("delta_plus_sph",))
