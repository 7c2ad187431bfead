"""delta+-SPH: weakly compressible SPH with density diffusion and particle shifting (Sun et
al. 2017; docs/method.md section 6d).  ``scheme.py``: fields, passes, parameters, evaluation
and step; ``passes.py``: the passes' init/pair/finish functions, run by every backend's
generic loop."""
from ..base import Scheme
from .scheme import FIELDS, PASSES, evaluate, initial_fields, make_params, step

SCHEME = Scheme(name="delta_plus_sph", fields=FIELDS, passes=PASSES, make_params=make_params,
                evaluate=evaluate, step=step, initial_fields=initial_fields,
                start_volume="lattice", h_margin=1.0,
                switches=("viscous_operator", "shift_correction", "pressure_gradient",
                          "divergence", "stress_divergence"),
                doc="weakly compressible SPH with density diffusion and shifting (Sun et al. "
                    "2017)")
