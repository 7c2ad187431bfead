"""WCMFM: the weakly compressible meshless finite-mass method of the paper (GIZMO's MFM with
a barotropic EOS; docs/method.md sections 1-6c).  ``scheme.py``: fields, passes, parameters,
evaluation and step; ``passes.py``: the passes' init/pair/finish functions."""
from ..base import Scheme
from .scheme import FIELDS, PASSES, SWITCHES, evaluate, make_params, step

SCHEME = Scheme(name="wcmfm", fields=FIELDS, passes=PASSES, make_params=make_params,
                evaluate=evaluate, step=step, switches=SWITCHES,
                doc="weakly compressible meshless finite-mass method (Hopkins 2015; the paper)")
