"""Pseudo-spectral incompressible Navier-Stokes solver for the triply periodic box [0, 2 pi)^3.

A reference independent of sphles (pure numpy) for the Taylor-Green vortex (TGV) at low
Reynolds number, where a spectral DNS converges at modest resolution.

Equations (rho = 1): du/dt = P[u x omega] - nu |k|^2 u in Fourier space, the rotational
form of the nonlinear term (u.grad u = omega x u + grad |u|^2/2; the gradient is absorbed
into the pressure). P is the Leray projection onto divergence-free fields,
P(a)_k = a_k - k (k.a_k) / |k|^2, which eliminates the pressure
(Canuto, Hussaini, Quarteroni & Zang, "Spectral Methods in Fluid Dynamics", Springer 1988,
sec. 7.2; "Spectral Methods: Evolution to Complex Geometries...", 2007, sec. 3.3).

Method:
- Fourier collocation on n^3 points, real-to-complex FFTs (numpy.fft.rfftn).
- The product u x omega is formed in physical space. A product of two fields with
  wavenumbers |k_i| <= K has wavenumbers up to 2K; on an n-point grid the part beyond
  n/2 aliases onto k - n. The 2/3 rule (Orszag 1971, J. Atmos. Sci. 28:1074; Canuto et al.
  1988 sec. 3.2.2) zeroes every mode with max_i |k_i| >= n/3 after each product, so the
  aliased part (which lands at |k| >= n - 2K > K) never reaches a retained mode: the
  nonlinear term is the exact Galerkin truncation and conserves energy exactly.
- Time stepping: classical RK4 with an integrating factor exp(-nu |k|^2 t) (Canuto et al.
  1988 sec. 4.5; Rogallo 1981, NASA TM 81315): the viscous decay is integrated exactly, so
  a velocity field whose nonlinear term is a pure gradient (the 2-D Taylor-Green vortex)
  decays exactly as exp(-2 nu |k|^2 t) for any step.
- Step: a CFL condition dt <= cfl dx / max(|u|+|v|+|w|) and a viscous accuracy limit
  dt <= visc / (nu k_max^2) (with the integrating factor the viscous term cannot become
  unstable; the limit keeps the nonlinear forcing of the fastest-decaying retained mode
  resolved in time). Each output interval is split into equal steps, so outputs land on
  their times exactly.

Initial condition (Brachet, Meiron, Orszag, Nickel, Morf & Frisch 1983, J. Fluid Mech.
130:411): u = V0 sin x cos y cos z, v = -V0 cos x sin y cos z, w = 0 with V0 = 1, L = 1,
so Re = 1/nu. Exactly e_v(0) = 1/8 and <|omega|^2>(0) = 3/4, i.e. eps(0) = 3 nu / 4.

Outputs: e_v(t) = <|u|^2>/2 (box mean) and eps(t) = nu <|omega|^2> (= 2 nu <S:S> for
periodic incompressible flow), both from Parseval sums over the retained modes.

Command line:
    python validation/spectral_tgv.py --re 100 --n 32 64 --t-end 10 \\
        --out validation/reference/tgv_re100_n64.csv
"""
import argparse
import datetime
import sys
import time
from pathlib import Path

import numpy as np

BOX = 2.0 * np.pi


def tgv3d(x, y, z):
    """The 3-D Taylor-Green vortex of Brachet et al. (1983) with V0 = 1."""
    u = np.sin(x) * np.cos(y) * np.cos(z)
    v = -np.cos(x) * np.sin(y) * np.cos(z)
    return np.stack([u, v, np.zeros_like(u)])


def tgv2d(x, y, z):
    """The 2-D Taylor-Green vortex, an exact NS solution: u(t) = u(0) exp(-2 nu t)."""
    u = np.sin(x) * np.cos(y)
    v = -np.cos(x) * np.sin(y)
    return np.stack([u, v, np.zeros_like(u)])


INITIAL = {"tgv3d": tgv3d, "tgv2d": tgv2d}


class SpectralNS:
    """State and right-hand side of the dealiased Fourier-Galerkin NS system on n^3 points.

    ``velocity_hat`` has shape (3, n, n, n//2 + 1): the rfftn of each component (numpy's
    unnormalised forward transform, so a box mean is a Parseval sum divided by n^6).
    """

    def __init__(self, n, nu, initial="tgv3d"):
        if n < 4 or n % 2:
            raise ValueError("n must be an even integer >= 4")
        self.n = n
        self.nu = float(nu)
        self.time = 0.0
        k_full = np.fft.fftfreq(n, 1.0 / n)
        k_half = np.fft.rfftfreq(n, 1.0 / n)
        self.k = [k_full[:, None, None], k_full[None, :, None], k_half[None, None, :]]
        self.k2 = self.k[0] ** 2 + self.k[1] ** 2 + self.k[2] ** 2
        # 1/|k|^2 for the projection; the mean mode (k = 0) has no pressure part.
        self.inv_k2 = np.where(self.k2 > 0, 1.0 / np.where(self.k2 > 0, self.k2, 1.0), 0.0)
        # 2/3 rule: retain max_i |k_i| < n/3 (strict: 3K < n is the alias-free condition).
        self.retained = ((np.abs(self.k[0]) < n / 3) & (np.abs(self.k[1]) < n / 3)
                         & (np.abs(self.k[2]) < n / 3))
        self.k_max = np.floor((n - 1) / 3)
        # Parseval weights of the half spectrum: the kz = 0 and kz = n/2 planes hold their
        # own conjugates, every other kz > 0 stands for itself and -kz.
        self.weight = np.full(k_half.shape, 2.0)
        self.weight[0] = 1.0
        self.weight[-1] = 1.0
        self.weight = self.weight[None, None, :]
        grid = np.arange(n) * BOX / n
        x, y, z = np.meshgrid(grid, grid, grid, indexing="ij")
        field = INITIAL[initial](x, y, z) if isinstance(initial, str) else initial(x, y, z)
        u_hat = np.fft.rfftn(np.asarray(field, dtype=float), axes=(1, 2, 3))
        # Start on the discrete solution manifold: divergence-free, no unresolved modes.
        self.velocity_hat = self.project(u_hat) * self.retained

    def project(self, a_hat):
        """Leray projection: remove the component of a_hat along k."""
        k_dot_a = self.k[0] * a_hat[0] + self.k[1] * a_hat[1] + self.k[2] * a_hat[2]
        return np.stack([a_hat[i] - self.k[i] * k_dot_a * self.inv_k2 for i in range(3)])

    def curl_hat(self, u_hat):
        kx, ky, kz = self.k
        return 1j * np.stack([ky * u_hat[2] - kz * u_hat[1],
                              kz * u_hat[0] - kx * u_hat[2],
                              kx * u_hat[1] - ky * u_hat[0]])

    def to_physical(self, a_hat):
        return np.fft.irfftn(a_hat, s=(self.n,) * 3, axes=(1, 2, 3))

    def nonlinear(self, u_hat):
        """P[u x omega], dealiased by the 2/3 rule."""
        u = self.to_physical(u_hat)
        w = self.to_physical(self.curl_hat(u_hat))
        cross = np.stack([u[1] * w[2] - u[2] * w[1],
                          u[2] * w[0] - u[0] * w[2],
                          u[0] * w[1] - u[1] * w[0]])
        return self.project(np.fft.rfftn(cross, axes=(1, 2, 3)) * self.retained)

    def step(self, dt):
        """One integrating-factor RK4 step: v = exp(nu k^2 t) u obeys dv/dt = exp(nu k^2 t) N."""
        half = np.exp(-self.nu * self.k2 * (0.5 * dt))
        full = half * half
        u0 = self.velocity_hat
        a = self.nonlinear(u0)
        b = self.nonlinear(half * (u0 + 0.5 * dt * a))
        c = self.nonlinear(half * u0 + 0.5 * dt * b)
        d = self.nonlinear(full * u0 + dt * half * c)
        self.velocity_hat = full * u0 + (dt / 6.0) * (full * a + 2.0 * half * (b + c) + d)
        self.time += dt

    def mean_square(self, a_hat):
        """Box mean of |a|^2 by Parseval over the half spectrum."""
        return float(np.sum(self.weight * np.abs(a_hat) ** 2)) / self.n ** 6

    def kinetic_energy(self):
        return 0.5 * self.mean_square(self.velocity_hat)

    def dissipation(self):
        """nu <|omega|^2>, equal to 2 nu <S:S> for a periodic divergence-free field."""
        return self.nu * self.mean_square(self.curl_hat(self.velocity_hat))

    def max_divergence(self):
        """max |div u| over the grid, relative to max |grad u| (round-off size if projected)."""
        div_hat = 1j * sum(self.k[i] * self.velocity_hat[i] for i in range(3))
        div = np.fft.irfftn(div_hat, s=(self.n,) * 3, axes=(0, 1, 2))
        grad = [self.to_physical(1j * self.k[j] * self.velocity_hat) for j in range(3)]
        return float(np.max(np.abs(div)) / max(np.max(np.abs(g)) for g in grad))

    def stable_dt(self, cfl, visc):
        u = self.to_physical(self.velocity_hat)
        speed = float(np.max(np.abs(u[0]) + np.abs(u[1]) + np.abs(u[2])))
        dx = BOX / self.n
        dt_cfl = cfl * dx / speed if speed > 0 else np.inf
        dt_visc = visc / (self.nu * 3.0 * self.k_max ** 2) if self.nu > 0 else np.inf
        return min(dt_cfl, dt_visc)


def run_tgv(n, re, t_end, dt=None, cfl=0.5, visc=1.0, output_interval=0.05, times=None,
            initial="tgv3d"):
    """Integrate the TGV (or ``initial``, a name in INITIAL or a callable f(x, y, z) -> (3, ...)).

    Samples at ``times`` (sorted, starting at 0) or every ``output_interval`` up to t_end.
    Each interval between samples is split into equal steps no longer than ``dt`` if given,
    else no longer than the CFL/viscous limit at the interval's start.
    Returns dict(t, e_v, eps, eps_t, dt_max, steps, n, re): eps_t = -de_v/dt by second-order
    finite differences of the samples (central inside, one-sided at the ends).
    """
    solver = SpectralNS(n, 1.0 / re, initial)
    if times is None:
        count = int(round(t_end / output_interval))
        times = np.linspace(0.0, count * output_interval, count + 1)
    times = np.asarray(times, dtype=float)
    if times[0] != 0.0 or np.any(np.diff(times) <= 0):
        raise ValueError("times must start at 0 and increase")
    e_v = [solver.kinetic_energy()]
    eps = [solver.dissipation()]
    dt_max, steps = 0.0, 0
    for t_next in times[1:]:
        interval = t_next - solver.time
        dt_limit = dt if dt is not None else solver.stable_dt(cfl, visc)
        substeps = int(np.ceil(interval / dt_limit - 1e-9))
        h = interval / substeps
        for _ in range(substeps):
            solver.step(h)
        solver.time = t_next  # no drift from summing h
        dt_max, steps = max(dt_max, h), steps + substeps
        e_v.append(solver.kinetic_energy())
        eps.append(solver.dissipation())
    e_v, eps = np.array(e_v), np.array(eps)
    eps_t = -np.gradient(e_v, times, edge_order=2)
    return dict(t=times, e_v=e_v, eps=eps, eps_t=eps_t, dt_max=dt_max, steps=steps, n=n,
                re=re, solver=solver)


def parabolic_peak(t, y):
    """Time and value of the maximum of samples y(t) by a parabola through the top 3 samples."""
    i = int(np.argmax(y))
    if i == 0 or i == len(y) - 1:
        return float(t[i]), float(y[i])
    coeffs = np.polyfit(t[i - 1:i + 2], y[i - 1:i + 2], 2)
    t_peak = -coeffs[1] / (2.0 * coeffs[0])
    return float(t_peak), float(np.polyval(coeffs, t_peak))


def max_relative_difference(a, b):
    """max_t |a - b| / |b|, b the finer run."""
    return float(np.max(np.abs(a - b) / np.abs(b)))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--re", type=float, default=100.0)
    p.add_argument("--n", type=int, nargs="+", default=[32, 64],
                   help="resolutions; the last one is written, the others compared with it")
    p.add_argument("--t-end", type=float, default=10.0)
    p.add_argument("--cfl", type=float, default=0.5)
    p.add_argument("--interval", type=float, default=0.05, help="output interval")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    runs = []
    for n in a.n:
        start = time.perf_counter()
        r = run_tgv(n, a.re, a.t_end, cfl=a.cfl, output_interval=a.interval)
        r["seconds"] = time.perf_counter() - start
        t_peak, eps_peak = parabolic_peak(r["t"], r["eps"])
        balance = float(np.max(np.abs(r["eps_t"] - r["eps"])) / np.max(r["eps"]))
        print(f"N={n}: {r['steps']} steps, dt_max={r['dt_max']:.4g}, {r['seconds']:.1f} s; "
              f"eps peak t={t_peak:.4f} eps={eps_peak:.6f};\n    "
              f"max|eps_t - eps|/max eps = {balance:.2e} (eps_t by differences of the samples); "
              f"max div = {r['solver'].max_divergence():.1e}")
        runs.append(r)
    finest = runs[-1]
    notes = []
    for r in runs[:-1]:
        de = max_relative_difference(r["e_v"], finest["e_v"])
        deps = max_relative_difference(r["eps"], finest["eps"])
        line = (f"convergence N={r['n']} vs N={finest['n']} over t in [0, {a.t_end:g}]: "
                f"max rel diff e_v {de:.2e}, eps {deps:.2e}")
        print(line)
        notes.append(line)
    for t_probe in (2.0, 5.0, 10.0):
        if t_probe <= a.t_end:
            print(f"t={t_probe:g}: e_v={np.interp(t_probe, finest['t'], finest['e_v']):.6f} "
                  f"eps={np.interp(t_probe, finest['t'], finest['eps']):.6f}")
    if a.out is not None:
        t_peak, eps_peak = parabolic_peak(finest["t"], finest["eps"])
        a.out.parent.mkdir(parents=True, exist_ok=True)
        header = [
            "Taylor-Green vortex, pseudo-spectral incompressible DNS (validation/spectral_tgv.py)",
            "solver: Fourier-Galerkin, rotational form + Leray projection, 2/3-rule dealiasing, "
            "integrating-factor RK4",
            f"N={finest['n']} Re={a.re:g} nu={1.0 / a.re:g} V0=1 L=1 rho=1 box=[0,2pi)^3",
            f"dt_max={finest['dt_max']:.6g} (cfl={a.cfl:g}, {finest['steps']} steps), "
            f"output interval {a.interval:g}",
            f"date: {datetime.date.today().isoformat()}",
            *notes,
            f"eps peak (parabolic): t={t_peak:.4f} eps={eps_peak:.6f}",
            "e_v = <|u|^2>/2 (box mean), eps = nu <|omega|^2>",
            "t,e_v,eps",
        ]
        data = np.column_stack([finest["t"], finest["e_v"], finest["eps"]])
        np.savetxt(a.out, data, delimiter=",", fmt=["%.4f", "%.12e", "%.12e"],
                   header="\n".join(header), comments="# ")
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
