"""Pieces the models share: the kernel (Shepard) filter <f>_K and the model's force terms.

<f>_i = sum_j W(r_ij, H_i) V_j f_j / sum_j W(r_ij, H_i) V_j over i's neighbours and i
itself: the SPH kernel as the LES filter (paper section 3: the coarse-graining at D_K).  It
reproduces constants exactly on any arrangement, and a Fourier mode of wavenumber k to
1 - O((k H)^2).
"""
import math

from ..engine import Field
from ..jit import physics
from ..kernels import kernel_w_inv

#: K of the Monaghan-Cleary pair viscous term in 3-D, 2 (d + 2) (docs/method.md section 7):
#: sum_j V_j K mu pi_ij grad_i W_ij = mu lap v + 2 mu grad div v for a smooth v
MONAGHAN_CLEARY_K = 10.0

#: Fields more than one model uses.
SMALL_SCALE_VELOCITY = Field("v_small", 3, "derived", initial=0.0,
                             doc="small-scale velocity v' = v - <v>_K (SFS model)")
MODEL_VISCOSITY = Field("eta_model", 1, "derived", initial=0.0,
                        doc="the SFS model's viscosity of its own force (not the scheme's)")
MODEL_RATE = Field("sfs_rate", 1, "derived", initial=0.0,
                   doc="the SFS model's damping rate gamma (1/time)")


@physics
def self_weight(kid, vol_i, H_i):
    """W(0, H_i) V_i: particle i's own weight in <f>_K."""
    return kernel_w_inv(kid, 0.0, 1.0 / H_i) * vol_i


@physics
def neighbour_weight(kid, r2, vol_j, H_i):
    """W(r_ij, H_i) V_j (0 beyond H_i or for a coincident pair)."""
    hinv = 1.0 / H_i
    if r2 <= 0.0 or r2 * hinv * hinv >= 1.0:
        return 0.0
    return kernel_w_inv(kid, math.sqrt(r2), hinv) * vol_j


@physics
def add_force(force, acc, i, F, m):
    """force_i += F, acc_i += F / m (the rates of the model's own force)."""
    for c in range(3):
        force[i, c] += F[c]
        acc[i, c] += F[c] / m


@physics
def zero_force_init(ins, i, Si, prm):
    """A force pass's accumulator: (0, 0, 0)."""
    return 0.0, 0.0, 0.0


def model_spec(name, constant, reference, **parts):
    """The arguments of sphles.sfs.register_sfs_model for a model of this package."""
    return dict(name=name, constant=constant, reference=reference, **parts)
