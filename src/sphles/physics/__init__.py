"""Pure physics functions more than one scheme uses: the EOS (``eos``), the minimum image
and moving-least-squares matrices (``geometry``), particle shifting's law (``shifting``),
the eddy-viscosity models' operators (``sfs``) and the pieces every pass shares (array
access, signal velocity, time step, kicks and drifts, the per-step summary: ``passes``).

What only one scheme uses lives with it (``sphles.schemes.<name>``: WCMFM's H solve, faces,
limiters, Riemann solver, face viscosity and mitigation).  Every function takes scalars and
tuples and returns scalars or tuples; none allocates.  They are compiled with
:func:`sphles.jit.physics` and called from the passes' functions that every backend's loops
run (:mod:`sphles.engine`).
"""
