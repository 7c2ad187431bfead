"""The pass engine: the fields a scheme declares, its passes, and the shapes of loop every
backend runs them with (docs/extending.md).

A scheme is a table of :class:`Field` and a table of :class:`Pass`; each pass says which
*shape* of loop it is and carries the small pure functions (compiled with
:func:`sphles.jit.physics`) that the loop calls per particle and per pair.  Every backend
has exactly one loop per shape (``backends/cpu.py``: a ``prange`` loop over the Verlet list;
``backends/cuda.py``: a kernel over the device cell grid), stamped out per pass and cached;
no backend names a scheme or a pass.

``ins`` and ``outs`` below are the tuples of the pass's ``reads`` and ``writes`` arrays, in
that order (the placeholders ``velocity`` and ``mass`` bound to the evaluation's fields, see
:meth:`Pass.bound`); ``prm`` the scheme's parameter record; ``kid`` the kernel id, a
compile-time constant of the loop; (dx, dy, dz) = x_j - x_i (minimum image), r2 its square.

========================  =====================================================================
shape                     the loop (per owned particle i)
========================  =====================================================================
``GATHER``                ``acc = init(ins, i, prm)``; for every listed neighbour j:
                          ``acc = pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid)``;
                          ``finish(acc, ins, outs, i, prm)``.  i writes only its own outputs.
``ANTISYMMETRIC``         each pair once, with r_ij < max(H_i, H_j) (H the ``support``
                          field): ``c = pair(dx, dy, dz, r2, Sa, Sb, prm, kid)`` for the
                          particles a, b of the pair in id order (a the lower id,
                          x_b - x_a), ``S = side(ins, k, prm)``: a's share, a tuple of
                          ``len(mirror)`` floats; b's share is, column by column, its
                          negative (``mirror`` '-': a flux, +F to one side and -F to the
                          other) or the same ('+': a symmetric sum), and the last ``maxima``
                          columns are maxima (e.g. a signal velocity; '+').  Each
                          particle's accumulator starts from ``init(ins, i, S_i, prm)``; its
                          total reaches ``finish(acc, ins, outs, i, prm)``.  Reduced so
                          that the result does not depend on the thread count.  (A pair
                          whose two shares are not related so is a GATHER pass.)
``ITERATED``              a pair sum inside a per-particle root find for the support radius
                          H: ``s = guess(ins, i, cap, prm)`` (cap: the largest H the
                          neighbour search covers); up to ``iterations`` times
                          ``acc = init(ins, i, s, prm)``, the pair sum
                          ``acc = pair(acc, ins, i, j, dx, dy, dz, r2, s, prm, kid)``,
                          ``s, status = step(acc, ins, i, s, cap, prm)`` until status is not
                          ITERATE; ``finish(acc, s, ins, outs, i, prm)``.  A particle whose
                          status is not CONVERGED counts as failed: the backend widens the
                          search and solves again.
``PARTICLE``              ``update(ins, outs, i, h, box, prm)``, no neighbours; h a scalar
                          of the call (a kick's step; 0 where none), box the periodic box
                          (a drift wraps into it).
========================  =====================================================================

Exact antisymmetry: the ANTISYMMETRIC pair is evaluated with its operands in id order on
every backend and rank, so both particles of a pair receive the results of one computation,
and a '-' column's quantity is conserved to round-off.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

#: The pass shapes (module docstring).
GATHER = "gather"
ANTISYMMETRIC = "antisymmetric"
ITERATED = "iterated"
PARTICLE = "particle"
SHAPES = (GATHER, ANTISYMMETRIC, ITERATED, PARTICLE)

#: Status of an ITERATED pass's ``step``: evaluate again, solved; anything else has failed.
ITERATE = 0
CONVERGED = 1

#: The functions each shape calls, in the order its loop factories take them.
SHAPE_FUNCTIONS = {
    GATHER: ("init", "pair", "finish"),
    ANTISYMMETRIC: ("side", "init", "pair", "finish"),
    ITERATED: ("guess", "init", "pair", "step", "finish"),
    PARTICLE: ("update",),
}


@dataclass(frozen=True)
class Field:
    """One per-particle array: ``components`` columns (1: a flat array), ``kind`` 'real'
    (the run's precision) or 'int'; ``snapshot`` the GADGET/GIZMO dataset name, if any.

    Roles: ``conserved`` (evolved by the equations, or a permanent label), ``carried`` (not
    evolved but needed to continue a step), ``derived`` (recomputed by every evaluation),
    ``scratch`` (temporaries of the integrator, never written out)."""
    name: str
    components: int
    role: str
    kind: str = "real"
    snapshot: str | None = None
    doc: str = ""
    initial: float | None = None   # value at allocation (None: written before it is read)

    def shape(self, n):
        return (n,) if self.components == 1 else (n, self.components)


@dataclass(frozen=True)
class Pass:
    """A loop over particles (and their neighbours) of one of the :data:`SHAPES`: the fields
    it reads and writes and the functions its loop calls (module docstring).

    ``neighbour_reads``: what the pair functions read of neighbour j, i.e. what a
    distributed run refreshes in its ghost copies before the pass.  ``timer``: the key of
    its time in ``backend.timings`` (default: its name)."""
    name: str
    reads: tuple
    writes: tuple
    shape: str = GATHER
    neighbour_reads: tuple = ()
    init: Callable | None = None
    pair: Callable | None = None
    finish: Callable | None = None
    side: Callable | None = None          # ANTISYMMETRIC: a particle's side of a pair
    mirror: str = ""                      # ANTISYMMETRIC: per column, '-' or '+' (b's share)
    maxima: int = 0                       # ANTISYMMETRIC: the last ``maxima`` are maxima
    support: str = "H"                    # ANTISYMMETRIC: pairs interact within max(H_i, H_j)
    guess: Callable | None = None         # ITERATED: the iterate's start
    step: Callable | None = None          # ITERATED: one root-find step
    iterations: int = 0                   # ITERATED: at most this many steps
    update: Callable | None = None        # PARTICLE
    timer: str = ""

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise ValueError(f"pass {self.name!r}: unknown shape {self.shape!r}; "
                             f"allowed: {', '.join(SHAPES)}")
        missing = [k for k in SHAPE_FUNCTIONS[self.shape] if getattr(self, k) is None]
        if missing:
            raise ValueError(f"pass {self.name!r} of shape {self.shape} needs the functions "
                             f"{', '.join(missing)}")
        if self.shape == ANTISYMMETRIC and not (
                self.mirror and set(self.mirror) <= {"-", "+"}
                and 0 <= self.maxima <= self.columns
                and "-" not in self.mirror[self.columns - self.maxima:]):
            raise ValueError(f"pass {self.name!r}: an antisymmetric pass needs mirror, a "
                             f"string of '-' and '+' per column, and 0 <= maxima <= its "
                             f"length, the maxima '+' (got {self.mirror!r}, {self.maxima})")
        if self.shape == ITERATED and self.iterations < 1:
            raise ValueError(f"pass {self.name!r}: an iterated pass needs iterations >= 1")

    @property
    def columns(self):
        """Floats per share of an ANTISYMMETRIC pass."""
        return len(self.mirror)

    @property
    def functions(self):
        """The shape's functions in the order of :data:`SHAPE_FUNCTIONS`."""
        return tuple(getattr(self, k) for k in SHAPE_FUNCTIONS[self.shape])

    @property
    def pair_pass(self):
        """Whether the loop walks neighbours."""
        return self.shape != PARTICLE

    @property
    def label(self):
        return self.timer or self.name

    def bound(self, names, velocity="v", mass="m"):
        """``names`` (reads, writes or neighbour_reads) with the placeholders ``velocity``
        and ``mass`` bound to the evaluation's fields."""
        sub = {"velocity": velocity, "mass": mass}
        return tuple(sub.get(k, k) for k in names)


def real_params(params, dtype):
    """The record with every float field of type ``dtype`` (np.float32 for a float32 GPU
    build, whose kernels must not meet a float64 constant)."""
    return params._replace(**{k: dtype(v) for k, v in params._asdict().items()
                              if isinstance(v, float)})


#: Columns of the per-step reduction (sums, then minima, then maxima) that feed
#: series.csv and the state checks; see physics.passes.summary_terms.
SERIES_SUMS = ("mass", "two_e_kin", "momentum_x", "momentum_y", "momentum_z",
               "vol_vorticity2", "vol_sfs_dissipation", "non_finite", "internal_energy",
               "volume")
SERIES_MINS = ("rho_min", "h_min", "dt_min")
SERIES_MAXS = ("rho_max", "speed_max", "kappa_max", "h_max", "closure_max")


# -- source of the loops' per-column code (both backends stamp their loops out of it) ----------
def column_names(prefix, n):
    """'p0, p1, ..., p{n-1}' (a tuple target or value in generated source)."""
    return ", ".join(f"{prefix}{q}" for q in range(n))


def share_lines(p, indent, share, sign, target):
    """Source lines of the ANTISYMMETRIC pass ``p``: the share tuple ``share`` as seen by
    one particle, ``v{q}`` (times ``sign``, +-1.0, in a '-' column), and for each column
    q the statement ``target(q, v)`` returns (one line)."""
    pad = " " * indent
    lines = []
    for q, m in enumerate(p.mirror):
        lines.append(f"{pad}v{q} = {sign} * {share}[{q}]" if m == "-" else
                     f"{pad}v{q} = {share}[{q}]")
        lines.append(f"{pad}{target(q, f'v{q}')}")
    return "\n".join(lines)


def accumulate(p, acc):
    """target for :func:`share_lines`: add v to the scalar ``acc``q (a sum), or keep the
    larger (the last ``p.maxima`` columns)."""
    sums = p.columns - p.maxima
    return lambda q, v: f"{acc}{q} += {v}" if q < sums else f"{acc}{q} = max({acc}{q}, {v})"
