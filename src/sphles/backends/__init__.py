"""Loop layers over the shared physics functions: ``cpu`` (numba parallel)."""
