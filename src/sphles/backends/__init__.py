"""Loop layers over the shared physics passes: ``cpu`` (numba parallel loops, Verlet list)
and ``cuda`` (numba-cuda kernels, cell grid on the device; ``pip install -e .[cuda]``)."""


def backend_class(name):
    """The backend class for ``run.backend``; the CUDA one is imported only when asked for,
    so the CPU path never needs numba-cuda."""
    if name == "cpu":
        from .cpu import CPUBackend
        return CPUBackend
    if name == "cuda":
        from .cuda import CUDABackend
        return CUDABackend
    raise ValueError(f"unknown backend {name!r}; allowed: cpu, cuda")
