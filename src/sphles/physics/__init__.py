"""Pure pair and per-particle physics functions shared by all backends.

Every function here takes scalars and tuples and returns scalars or tuples; none allocates.
They are compiled with :func:`sphles.jit.physics` and called from the loops in
``sphles.backends``.
"""
