"""2-D Taylor-Green vortex against the exact Navier-Stokes solution, for each scheme.

v = V0 exp(-2 nu t) (sin x cos y, -cos x sin y) on [0, 2 pi)^2 (planar: case.dimension = 2;
``--dimension 3``: the thin periodic 3-D box of 8 layers of the runs before the native 2-D
mode, kept for comparison), so e_v decays as exp(-4 nu t).  Prints per run: the decay rate from a fit of ln e_v over
t > t_end/10 against 4 nu, and the relative L2 velocity error at t_end (particles at their
positions against the exact field there), with the observed order between resolutions.

The exact solution is the incompressible one; a weakly compressible scheme converges to the
compressible solution, O(Ma^2) away.  ``--reference compressible`` adds the L2 error against
that solution (validation/compressible_tgv2d.py, the same equations solved spectrally on 64^2
points, converged to ~1e-7) and splits it into its smooth part (the error's Fourier modes
with max |k_i| <= --smooth-k, by the particle quadrature sum_i dv_i exp(-i k.x_i) / N) and
the rest, the particle-scale noise: sqrt(smooth^2 + noise^2) = the L2 error.
``--modes`` adds two parts of that error: the vortex's amplitude (signed; > 0: too little
dissipation) and the acoustic mode (the longitudinal part of k = (±2, 0), (0, ±2), the shape
of the vortex's pressure field).  ``--mode-times T ...`` prints both at those times, with the
acoustic mode of the run and of the solution (volume-weighted quadrature): the acoustic error
is a free sound wave, so its value at t_end depends on its phase and its envelope over a
period is the measure: the run's line then adds the rms of the L2 error and the acoustic
envelope over the stops in the last sound period (pi Ma), measures of the convergence that do
not depend on that phase.  ``--arrangement`` adds the consistency of the final
arrangement, with the exact vortex sampled at the particles: the error of delta+-SPH's
renormalised gradient J, split as above (smooth: the kernel's O((kH)^2) error; particle-scale:
the disorder's), and the run's viscous operator against nu lap u (factor and scatter), at
the run's densities.

    python benchmarks/tgv2d_convergence.py --re 100 --n 25 50 100 --t-end 2
    # the vortex of the SPH literature (Re = 100 in its unit box) to t = 4 pi, native and thin:
    python benchmarks/tgv2d_convergence.py --methods delta_plus_sph --n 50 --re 15.915494 \
        --t-end 12.566371 --dimension 2 3
    python benchmarks/tgv2d_convergence.py --methods delta_plus_sph --set scheme.n_ngb=268
    python benchmarks/tgv2d_convergence.py --methods delta_plus_sph --n 32 64 --reference compressible
    # delta+-SPH with every operator consistent: from the lattice the break-up excites a
    # sound wave that sets a floor from 64^2 on; from a jittered start (case.jitter=0.3) the
    # error converges at order 2.6 / 2.3 / 1.7 / 2.0 from 32^2 to 64^2 to 100^2 to 128^2 to
    # 200^2 (2.06 from 64^2 to 200^2; docs/results.md):
    python benchmarks/tgv2d_convergence.py --methods delta_plus_sph --n 32 64 100 \
        --reference compressible --modes --set scheme.shift_correction=true \
        'scheme.divergence="renormalised"' 'scheme.pressure_gradient="renormalised"' \
        'scheme.viscous_operator="stress_residual"' 'scheme.stress_divergence="renormalised"' \
        case.jitter=0.3
"""
import argparse
import math
from dataclasses import fields
import time

import sys
from pathlib import Path

import numpy as np

from sphles import Simulation, load_config
from sphles.state import ParticleState

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "validation"))
import compressible_tgv2d  # noqa: E402  (validation/ is not a package)

_REFERENCES = {}


def compressible_reference(re, mach, t_end, n=64):
    """(solver at t_end, t, e_v) of the weakly compressible equations' spectral solution
    (computed once per configuration)."""
    key = (re, mach, t_end, n)
    if key not in _REFERENCES:
        _REFERENCES[key] = compressible_tgv2d.run(n, re=re, mach=mach, t_end=t_end)
    return _REFERENCES[key]


def error_split(x, dv, ref_norm2, kmax):
    """(smooth, noise) parts of the relative L2 error of the in-plane error dv (2, N) at the
    points x: the Fourier modes max |k_i| <= kmax of dv by particle quadrature, and the rest."""
    k = np.arange(-kmax, kmax + 1)
    ex = np.exp(-1j * np.outer(x[:, 0], k))
    ey = np.exp(-1j * np.outer(x[:, 1], k))
    n = x.shape[0]
    smooth = 0.0
    for c in dv:
        coef = (ex * c[:, None]).T @ ey / n          # (kx, ky) coefficients
        smooth += float(np.sum(np.abs(coef) ** 2))   # mean of |smooth part|^2 (Parseval)
    total = float(np.sum(dv ** 2)) / n
    smooth = min(smooth, total)
    norm = ref_norm2 / n
    return math.sqrt(smooth / norm), math.sqrt((total - smooth) / norm)


def tgv_config(method, n, re, mach, extra, dimension=2):
    c_s = 1.0 / mach
    return load_config(None, ["run.progress_interval=1e9", "case.name=taylor_green_2d",
                              f"case.n={n}", "case.layers=8", "case.velocity=1.0",
                              f"case.dimension={dimension}",
                              f"fluid.c_s={c_s}", f"fluid.p_ref={0.25 * c_s * c_s}",
                              f"fluid.eta={1.0 / re}", f'scheme.method="{method}"', *extra])


def run(method, n, re, t_end, mach, extra, stops=(), at_stop=None, dimension=2):
    """The run to t_end; ``at_stop(sim)`` is called at each of the times ``stops`` (the steps
    are cut to land on them)."""
    nu = 1.0 / re                        # V0 = 1, k = 1
    sim = Simulation(tgv_config(method, n, re, mach, extra, dimension))
    vol = float(np.prod(sim.box))
    ts, es = [0.0], [0.5 * float(np.sum(sim.state.m * np.sum(sim.state.v ** 2, 1))) / vol]
    stops = sorted(t for t in stops if 0.0 < t <= t_end)
    t0 = time.perf_counter()
    while sim.t < t_end - 1e-12:
        target = next((t for t in stops if t > sim.t + 1e-12), t_end)
        sim.step(min(sim.dt, target - sim.t))
        if at_stop is not None and abs(sim.t - target) < 1e-12 and target in stops:
            at_stop(sim)
        ts.append(sim.t)
        es.append(0.5 * float(np.sum(sim.state.m * np.sum(sim.state.v ** 2, 1))) / vol)
    wall = time.perf_counter() - t0
    ts, es = np.array(ts), np.array(es)
    m = ts > 0.1 * t_end
    rate = -np.polyfit(ts[m], np.log(es[m]), 1)[0] / (4.0 * nu)
    x, v = sim.state.x, sim.state.v
    ue, ve = compressible_tgv2d.incompressible_velocity(x[:, 0], x[:, 1], sim.t, re)
    err = math.sqrt(np.sum((v[:, 0] - ue) ** 2 + (v[:, 1] - ve) ** 2 + v[:, 2] ** 2)
                    / np.sum(ue ** 2 + ve ** 2))
    return rate, err, sim.step_count, wall, sim


def compressible_errors(sim, uv, kmax):
    """(relative L2 error against the compressible solution's velocity uv (2, N) at the
    particles (v_z included), its smooth part, its particle-scale part (in-plane))."""
    x, v = sim.state.x, sim.state.v
    dv = np.stack([v[:, 0] - uv[0], v[:, 1] - uv[1]])
    norm2 = float(np.sum(uv ** 2))
    err = math.sqrt((float(np.sum(dv ** 2)) + float(np.sum(v[:, 2] ** 2))) / norm2)
    smooth, noise = error_split(x, dv, norm2, kmax)
    return err, smooth, noise


def mode_errors(sim, uv):
    """(vortex, acoustic) against the compressible solution's velocity uv (2, N) at the
    particles: the relative amplitude error of the vortex's own shape (sin x cos y,
    -cos x sin y) by least squares over the particles (signed: > 0 is too little
    dissipation), and the rms relative error of the longitudinal part of the modes (±2, 0),
    (0, ±2)."""
    x, v = sim.state.x, sim.state.v
    shape = compressible_tgv2d.incompressible_velocity(x[:, 0], x[:, 1], 0.0)
    vortex = float(np.sum(v[:, :2].T * shape) / np.sum(uv * shape)) - 1.0
    n = len(x)
    acoustic, _ = acoustic_amplitudes(x, np.full(n, 1.0 / n), v[:, :2].T - uv)
    return vortex, acoustic / math.sqrt(float(np.sum(uv ** 2)) / n)


def acoustic_amplitudes(x, w, field):
    """rms amplitude of the longitudinal part of the modes (±2, 0), (0, ±2) of a velocity
    field (2, N) at the particles x, by the quadrature with the weights w (sum 1: the
    particles' volumes, so that the vortex's own mode does not alias into (2, 0) on a
    deformed arrangement), and the complex coefficient of (2, 0)."""
    e2, c20 = 0.0, 0j
    for kx, ky in ((2, 0), (0, 2)):      # each with its conjugate (-kx, -ky): factor 2
        c = (field * w) @ np.exp(-1j * (kx * x[:, 0] + ky * x[:, 1]))
        cl = (kx * c[0] + ky * c[1]) / math.hypot(kx, ky)
        e2 += 2.0 * abs(cl) ** 2
        if kx:
            c20 = cl
    return math.sqrt(e2), c20


def mode_history(ref):
    """A callback for :func:`run` that prints, at each stop, the vortex's amplitude error and
    the acoustic mode of the run, of the compressible solution (advanced alongside) and of
    their difference, relative to the solution's rms velocity.  ``at_stop.history`` keeps
    (t, L2 error against the solution, acoustic error) for :func:`last_period`.  ``ref``: a
    compressible_tgv2d.CompressibleTGV2D at t = 0."""

    def at_stop(sim):
        ref.advance(sim.t)
        x, v = sim.state.x, sim.state.v
        uv = ref.velocity_at(x[:, 0], x[:, 1])
        rms = math.sqrt(float(np.sum(uv ** 2)) / len(x))
        l2, _, _ = compressible_errors(sim, uv, 1)
        vortex, _ = mode_errors(sim, uv)
        w = sim.state.m / sim.host("rho")[0]
        w = w / np.sum(w)
        a_run, c_run = acoustic_amplitudes(x, w, v[:, :2].T)
        a_ref, c_ref = acoustic_amplitudes(x, w, uv)
        a_err, _ = acoustic_amplitudes(x, w, v[:, :2].T - uv)
        print(f"  t = {sim.t:.3f}: vortex amplitude {vortex:+.3e}; acoustic run {a_run / rms:.3e}"
              f" (2,0) {c_run / rms:.2e}, solution {a_ref / rms:.3e} (2,0) {c_ref / rms:.2e},"
              f" error {a_err / rms:.3e}", flush=True)
        at_stop.history.append((sim.t, l2, a_err / rms))
    at_stop.history = []
    return at_stop


def last_period(history, t_end, period):
    """(rms of the L2 error, largest acoustic error, number of stops) over the stops in
    (t_end - period, t_end]: measures that do not depend on the sound wave's phase."""
    h = [(e, a) for t, e, a in history if t > t_end - period - 1e-9]
    if not h:
        return math.nan, math.nan, 0
    return math.sqrt(sum(e * e for e, _ in h) / len(h)), max(a for _, a in h), len(h)


def arrangement_errors(sim, kmax, extra):
    """The final arrangement's consistency, with the exact unit vortex u = (sin x cos y,
    -cos x sin y) sampled at sim's particles and the run's densities (delta+-SPH's
    operators, with the run's options ``extra`` for a delta+-SPH run): (smooth,
    particle-scale) relative error of the renormalised gradient J, and (factor, scatter) of
    the viscous acceleration (that with viscosity less that without) against the exact
    nu lap u = -2 nu u (least-squares factor, rms of the rest relative)."""
    cfg = sim.cfg
    keep = list(extra) if cfg.scheme.method == "delta_plus_sph" else []
    keep += ["scheme.shift_correction=false"]
    st = ParticleState(*(np.array(getattr(sim.state, f.name)) for f in fields(ParticleState)))
    st.v[:] = 0.0
    st.v[:, :2] = compressible_tgv2d.incompressible_velocity(st.x[:, 0], st.x[:, 1], 0.0).T
    rho = np.array(sim.host("rho")[0])
    out = []
    for eta in (cfg.fluid.eta, 0.0):
        probe = Simulation(tgv_config("delta_plus_sph", cfg.case.n, 1.0, 1.0 / cfg.fluid.c_s,
                                      keep + [f"fluid.eta={eta}"], cfg.case.dimension),
                           state=st)
        probe.backend.upload({"rho": rho})
        probe.evaluate()
        out.append((probe.state.x, probe.host("J")[0], probe.acc[:, :2].copy()))
    (x, J, acc), (x0, _, acc0) = out
    assert np.array_equal(x, x0)
    exact = np.stack([np.cos(x[:, 0]) * np.cos(x[:, 1]), -np.sin(x[:, 0]) * np.sin(x[:, 1]),
                      np.sin(x[:, 0]) * np.sin(x[:, 1]), -np.cos(x[:, 0]) * np.cos(x[:, 1])])
    d = np.stack([J[:, 0], J[:, 1], J[:, 3], J[:, 4]]) - exact
    smooth, noise = error_split(x, d, float(np.sum(exact ** 2)), kmax)
    lap = -2.0 * cfg.fluid.eta * compressible_tgv2d.incompressible_velocity(x[:, 0], x[:, 1],
                                                                            0.0).T
    visc = acc - acc0
    factor = float(np.sum(visc * lap) / np.sum(lap * lap))
    scatter = math.sqrt(float(np.sum((visc - factor * lap) ** 2) / np.sum(lap * lap)))
    return smooth, noise, factor, scatter


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", nargs="+", default=["wcmfm", "delta_plus_sph"])
    ap.add_argument("--n", nargs="+", type=int, default=[25, 50, 100])
    ap.add_argument("--re", type=float, default=100.0)
    ap.add_argument("--mach", type=float, default=0.1, help="V0 / c_s")
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--set", nargs="*", default=[], help="more config overrides")
    ap.add_argument("--dimension", nargs="+", type=int, choices=(2, 3), default=[2],
                    help="2: planar runs (the default); 3: the thin periodic 3-D box of 8 "
                         "layers; both: the table has a row for each")
    ap.add_argument("--reference", choices=("incompressible", "compressible"),
                    default="incompressible",
                    help="compressible: also the error against the weakly compressible "
                         "solution, split into smooth and particle-scale parts")
    ap.add_argument("--save", default="",
                    help="directory: each run's final x, v, m, rho, t as METHOD_N.npz (for "
                         "analysis)")
    ap.add_argument("--smooth-k", type=int, default=4,
                    help="largest |k_i| of the error's smooth part (--reference compressible)")
    ap.add_argument("--modes", action="store_true",
                    help="with --reference compressible: the error of the vortex mode and "
                         "of the acoustic mode (module docstring)")
    ap.add_argument("--mode-times", nargs="+", type=float, default=[],
                    help="with --reference compressible: the vortex amplitude and acoustic "
                         "mode of the run and of the solution at these times (whether the "
                         "acoustic error is a phase or an amplitude error)")
    ap.add_argument("--arrangement", action="store_true",
                    help="the consistency error of the final arrangement (module docstring)")
    a = ap.parse_args(argv)
    print(f"2-D TGV, Re = {a.re:g}, Ma = {a.mach:g}, t_end = {a.t_end:g}, "
          f"overrides {a.set}")
    wc = a.reference == "compressible"
    if wc:
        ref = compressible_reference(a.re, a.mach, a.t_end)
        rate = compressible_tgv2d.decay_rate(ref[1], ref[2], 0.1 * a.t_end) * a.re / 4.0
        print(f"compressible reference (64^2 spectral): decay rate / 4 nu - 1 = {rate - 1:+.4f}")
        print("| method | n | decay rate / 4 nu - 1 | L2 velocity error | order | L2 vs "
              "compressible | order | smooth part | particle-scale part | steps | wall s |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
    else:
        print("| method | n | decay rate / 4 nu - 1 | L2 velocity error | order | steps | "
              "wall s |")
        print("|---|---|---|---|---|---|---|")

    def order(prev, n, e):
        return "" if prev is None else f"{math.log(prev[1] / e) / math.log(n / prev[0]):.2f}"

    for method, dim in [(m, d) for m in a.methods for d in a.dimension]:
        label = method if dim == 2 else f"{method} (thin 3-D)"
        prev = prev_wc = None
        for n in a.n:
            hist = None
            if wc and a.mode_times:
                print(f"{method} {n}^2: modes over time", flush=True)
                hist = mode_history(compressible_tgv2d.CompressibleTGV2D(64, re=a.re,
                                                                         mach=a.mach))
            rate, err, steps, wall, sim = run(method, n, a.re, a.t_end, a.mach, a.set,
                                              a.mode_times, hist, dim)
            if hist is not None:
                period = math.pi * a.mach          # of the k = 2 sound wave: 2 pi / (2 c_s)
                l2, env, k = last_period(hist.history, a.t_end, period)
                print(f"  last sound period ({k} stops in t > {a.t_end - period:.3f}): L2 vs "
                      f"compressible rms {l2:.3e}, acoustic envelope {env:.3e}", flush=True)
            if a.save:
                Path(a.save).mkdir(parents=True, exist_ok=True)
                np.savez(Path(a.save) / f"{method}_{n}{'' if dim == 2 else '_thin'}.npz", x=sim.state.x, v=sim.state.v,
                         m=sim.state.m, rho=sim.host("rho")[0], t=sim.t,
                         overrides=np.array(a.set))
            row = f"| {label} | {n} | {rate - 1.0:+.4f} | {err:.3e} | {order(prev, n, err)} |"
            if wc:
                x = sim.state.x
                uv = ref[0].velocity_at(x[:, 0], x[:, 1])    # once: both tables use it
                e, smooth, noise = compressible_errors(sim, uv, a.smooth_k)
                row += f" {e:.3e} | {order(prev_wc, n, e)} | {smooth:.3e} | {noise:.3e} |"
                prev_wc = (n, e)
            print(f"{row} {steps} | {wall:.1f} |", flush=True)
            if wc and a.modes:
                vortex, acoustic = mode_errors(sim, uv)
                print(f"  modes: vortex amplitude {vortex:+.3e}, acoustic (±2, 0), (0, ±2) "
                      f"{acoustic:.3e}", flush=True)
            if a.arrangement:
                smooth, noise, factor, scatter = arrangement_errors(sim, a.smooth_k, a.set)
                print(f"  arrangement: renormalised gradient error smooth {smooth:.3e}, "
                      f"particle-scale {noise:.3e}; viscous operator / exact {factor:.4f}, "
                      f"scatter {scatter:.3f}", flush=True)
            prev = (n, err)


if __name__ == "__main__":
    main()
