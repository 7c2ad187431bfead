"""SFS models with fields and passes of their own (docs/sfs_models.md; docs/method.md
section 5b), which :mod:`sphles.sfs` registers (``MODELS``, the arguments of
:func:`sphles.sfs.register_sfs_model`):

- ``high_pass_sigma`` (:mod:`.high_pass`): the sigma viscosity of the small-scale gradient
  J' = J - <J>_K, acting on the small-scale velocity v' = v - <v>_K only (variational
  multiscale, small-small form);
- ``lagrangian_dynamic`` (:mod:`.dynamic`): Smagorinsky with its coefficient from the Germano
  identity, numerator and denominator averaged along the particles' paths (Meneveau, Lund &
  Cabot 1996);
- ``delta_les`` (:mod:`.delta_les`): delta-LES-SPH (Di Mascio et al. 2017; Antuono et al.
  2021): Smagorinsky viscosity and a turbulent density diffusion scaled by it (delta+-SPH);
- ``noise_drag`` (:mod:`.noise_drag`): sphles' own: a pairwise, momentum-conserving drag on
  the part of each pair's velocity difference that the resolved (linear) field does not
  explain, at a rate set by that residual's own size.
"""
from . import delta_les, dynamic, high_pass, noise_drag

#: The models' registrations, in the order sphles.sfs registers them.
MODELS = (high_pass.MODEL, dynamic.MODEL, delta_les.MODEL, noise_drag.MODEL)
