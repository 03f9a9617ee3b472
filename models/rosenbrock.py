"""Linearly implicit steps of the continuous closed loop: Rosenbrock methods (RODAS family).

A Rosenbrock step with ``E = I/(gamma h) - J``, ``J = df/dx`` and ``f_t = df/dt``
at the step's start solves, stage by stage (Hairer & Wanner, *Solving ODEs
II*, section IV.7, transformed form),

    E k_i = f(t + c_i h, x + sum_j a_ij k_j) + sum_j (c_ij / h) k_j + d_i h f_t.

The methods here are stiffly accurate: the last stages' arguments are partial
sums (see :class:`Tableau`), the solution is the last argument plus the last
k, and the last k is the error estimate. Three tableaus are kept: RODAS4
(Hairer's ``rodas.f``), RODAS4P and RODAS5P (Steinebach), checked for their
orders in ``tests/test_rosenbrock.py``. RODAS4 loses its order on stiff
problems with slowly varying forcing (the Prothero-Robinson order reduction,
measured: order 1 on the test problem; on the paper scenario it needed 91,000
steps for a 7e-9 error), which is exactly this closed loop after the freeze
(eigenvalues to -11,000 1/s along a 0.05 Hz trajectory); RODAS4P and RODAS5P
satisfy the Prothero-Robinson conditions. :data:`METHOD` (RODAS5P) is the one
generated (``heli_cl_rodas5p``), with its continuous extension for output.

The linear solves use one LU factorisation of ``E`` per step
(:func:`lu_solver`): Doolittle elimination without pivoting, written out
symbolically so that CasADi drops the structural zeros, in a fill-reducing
symmetric order (:func:`closed_loop_order`: approximate minimum degree of the
Jacobian's pattern; the closed loop's Jacobian has 53 of 121 entries, its
theta_dot and psi_dot rows and columns are full, and in the natural order they
fill L in almost completely: 53 of its 55 entries below the diagonal and 39 of
U's 55 above it are structurally nonzero, 29 and 22 in this order;
the whole generated step 6,876 SX instructions in the natural order, 5,899 in
this one, when it still evaluated J at its start; 5,882 since it takes J, on
the pattern :func:`closed_loop_jac_pattern`, and returns J at its end, see
:func:`closed_loop_step`). No pivoting: every diagonal entry of ``E`` starts at
``1/(gamma h) - J_kk`` with ``J_kk <= 0`` here (kinematic rows have a zero
diagonal, velocity rows friction and feedback; a symmetric order keeps them on
the diagonal), and the generated step returns
the smallest pivot relative to its row of ``E``; the driver rejects a step
whose pivot ratio is below ``HELI_ROS_MIN_PIVOT`` (harness/include/heli_simulate.h)
and retries with h / 4 (measured on the paper scenario: smallest ratio 3.4e-3,
the same in both orders).
The regime of the freeze (t_s) is decided by the step's start, as
:func:`models.closedloop.rk4` does.

The amplifier clip (a kink of the right-hand side in x: ``|V_cmd| = V_max``) is
not smoothed: each step integrates one branch of it, ``mode`` per channel
(:func:`models.plant.clip_in_mode`: passing, or held at +V_max / -V_max), with
the Jacobian of that branch, and returns the branch's margins at the step's
end (:func:`models.plant.clip_margin`, >= 0 while the branch is the clip's
own). The driver (harness/src/simulate.c) locates a sign change of a margin
on the step's dense output, redoes the step to end there, and restarts in the
new branch; so the integrated trajectory is the one of the exact clip, with a
smooth right-hand side inside every step.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Tableau:
    """A stiffly accurate Rosenbrock method in Hairer & Wanner's transformed form.

    Stages 1..m have explicit arguments ``x + sum_j a_ij k_j``; every later
    stage's argument is the previous argument plus the previous k; the
    solution is the last argument plus the last k, and the last k is the
    error estimate (the embedded solution is the last stage's argument).

    Attributes
    ----------
    name : str
        Method name.
    order : int
        Order of the solution (the estimate is of order ``order - 1``).
    gamma : float
        Diagonal coefficient.
    a : tuple of tuples
        ``a[i][j]`` for stages i = 0..m-1 (row 0 empty).
    cc : tuple of tuples
        ``c_ij`` (coefficients of k_j / h) for stages i = 0..s-1 (row 0 empty).
    c : tuple of float
        Stage times (fractions of h), length s.
    d : tuple of float
        Coefficients of ``h f_t``, length s.
    dense : tuple of tuples
        Dense output: ``K_m = sum_j dense[m][j] k_j`` and, for theta in [0, 1],
        ``x(t + theta h) = (1 - theta) x + theta (x_next + (1 - theta) (K_0 + theta (K_1 + theta K_2 ...)))``
        (Steinebach's continuous extensions, as OrdinaryDiffEq.jl evaluates them).
    """

    name: str
    order: int
    gamma: float
    a: tuple[tuple[float, ...], ...]
    cc: tuple[tuple[float, ...], ...]
    c: tuple[float, ...]
    d: tuple[float, ...]
    dense: tuple[tuple[float, ...], ...] = ()

    @property
    def stages(self) -> int:
        """Number of stages s (one linear solve each)."""
        return len(self.cc)


#: RODAS4 (Hairer & Wanner, rodas.f METH = 1).
RODAS4 = Tableau(
    "rodas4", 4, 0.25,
    a=((),
       (0.1544000000000000e+01,),
       (0.9466785280815826e+00, 0.2557011698983284e+00),
       (0.3314825187068521e+01, 0.2896124015972201e+01, 0.9986419139977817e+00),
       (0.1221224509226641e+01, 0.6019134481288629e+01, 0.1253708332932087e+02, -0.6878860361058950e+00)),
    cc=((),
        (-0.5668800000000000e+01,),
        (-0.2430093356833875e+01, -0.2063599157091915e+00),
        (-0.1073529058151375e+00, -0.9594562251023355e+01, -0.2047028614809616e+02),
        (0.7496443313967647e+01, -0.1024680431464352e+02, -0.3399990352819905e+02, 0.1170890893206160e+02),
        (0.8083246795921522e+01, -0.7981132988064893e+01, -0.3152159432874371e+02, 0.1631930543123136e+02,
         -0.6058818238834054e+01)),
    c=(0.0, 0.386, 0.21, 0.63, 1.0, 1.0),
    d=(0.25, -0.1043, 0.1035, -0.3620000000000023e-01, 0.0, 0.0))

#: RODAS4P (Steinebach 1995: RODAS4 satisfying the Prothero-Robinson conditions).
RODAS4P = Tableau(
    "rodas4p", 4, 0.25,
    a=((),
       (3.0,),
       (1.831036793486759, 0.4955183967433795),
       (2.304376582692669, -0.05249275245743001, -1.176798761832782),
       (-7.170454962423024, -4.741636671481785, -16.31002631330971, -1.062004044111401)),
    cc=((),
        (-12.0,),
        (-8.791795173947035, -2.207865586973518),
        (10.81793056857153, 6.780270611428266, 19.53485944642410),
        (34.19095006749676, 15.49671153725963, 54.74760875964130, 14.16005392148534),
        (34.62605830930532, 15.30084976114473, 56.99955578662667, 18.40807009793095, -5.714285714285717)),
    c=(0.0, 0.75, 0.21, 0.63, 1.0, 1.0),
    d=(0.25, -0.5, -0.023504, -0.0362, 0.0, 0.0),
    dense=((25.09876703708589, 11.62013104361867, 28.49148307714626, -5.664021568594133, 0.0),
           (1.638054557396973, -0.7373619806678748, 8.477918219238990, 15.99253148779520, -1.882352941176471)))

#: RODAS5P (Steinebach 2023: order 5(4), 8 stages, Prothero-Robinson conditions).
RODAS5P = Tableau(
    "rodas5p", 5, 0.21193756319429014,
    a=((),
       (3.0,),
       (2.849394379747939, 0.45842242204463923),
       (-6.954028509809101, 2.489845061869568, -10.358996098473584),
       (2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641),
       (-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256,
        0.030198172008377946)),
    cc=((),
        (-14.155112264123755,),
        (-17.97296035885952, -2.859693295451294),
        (147.12150275711716, -1.41221402718213, 71.68940251302358),
        (165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306),
        (24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125, -0.6610691825249471),
        (30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783, -19.097331116725623,
         -28.087943162872662),
        (37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047, -40.06618937091002,
         -54.66780262877968, -9.48861652309627)),
    c=(0.0, 0.6358126895828704, 0.4095798393397535, 0.9769306725060716, 0.4288403609558664, 1.0, 1.0, 1.0),
    d=(0.21193756319429014, -0.42387512638858027, -0.3384627126235924, 1.8046452872882734, 2.325825639765069,
       0.0, 0.0, 0.0),
    dense=((25.948786856663858, -2.5579724845846235, 10.433815404888879, -2.3679251022685204, 0.524948541321073,
            1.1241088310450404, 0.4272876194431874, -0.17202221070155493),
           (-9.91568850695171, -0.9689944594115154, 3.0438037242978453, -24.495224566215796, 20.176138334709044,
            15.98066361424651, -6.789040303419874, -6.710236069923372),
           (11.419903575922262, 2.8879645146136994, 72.92137995996029, 80.12511834622643, -52.072871366152654,
            -59.78993625266729, -0.15582684282751913, 4.883087185713722)))

METHODS: dict[str, Tableau] = {m.name: m for m in (RODAS4, RODAS4P, RODAS5P)}


def lu_solver(m: Sequence[Sequence[object]],
              order: Sequence[int] | None = None) -> tuple[Callable[[list[object]], list[object]], list[list[object]]]:
    """LU factorisation (Doolittle, no pivoting) of a dense n x n matrix in a given elimination order, and its solve.

    The rows and columns are eliminated in ``order`` (a symmetric permutation ``P m P^T``: the diagonal
    entries stay on the diagonal, so the pivots are the diagonal entries as updated by the elimination).
    Zero entries (numbers or CasADi's structural zeros) are skipped by the arithmetic of the entries'
    type, so for symbolic entries a fill-reducing order (:func:`elimination_order`) gives fewer operations.

    Parameters
    ----------
    m : sequence of sequences
        The matrix, ``m[i][j]``, shape (n, n); entries numbers or symbolic expressions.
    order : sequence of int, optional
        The elimination order, a permutation of 0..n-1; default the natural order 0, 1, ..., n-1.

    Returns
    -------
    solve : callable
        ``solve(b) -> x`` with ``m x = b``, ``b`` and ``x`` of length n (forward then back substitution
        in ``order``).
    u : list of lists
        The factor U in the original indexing, shape (n, n): ``u[i][i]`` is the pivot of row i, ``u[i][j]``
        for j after i in ``order`` the rest of U's row (other entries: not part of U).

    Raises
    ------
    ValueError
        ``order`` is not a permutation of 0..n-1.
    """
    n = len(m)
    p = list(range(n)) if order is None else [int(i) for i in order]
    if sorted(p) != list(range(n)):
        raise ValueError(f"order: expected a permutation of 0..{n - 1}, got {list(order or [])}")
    u = [list(row) for row in m]
    low: list[list[object]] = [[0.0] * n for _ in range(n)]
    for a in range(n):
        k = p[a]
        for i in p[a + 1:]:
            low[i][k] = u[i][k] / u[k][k]
            for j in p[a + 1:]:
                u[i][j] = u[i][j] - low[i][k] * u[k][j]

    def solve(b: list[object]) -> list[object]:
        y = list(b)
        for a in range(n):
            i = p[a]
            for k in p[:a]:
                y[i] = y[i] - low[i][k] * y[k]
        x: list[object] = [0.0] * n
        for a in reversed(range(n)):
            i = p[a]
            s = y[i]
            for j in p[a + 1:]:
                s = s - u[i][j] * x[j]
            x[i] = s / u[i][i]
        return x

    return solve, u


def elimination_order(pattern: object) -> tuple[int, ...]:
    """A fill-reducing elimination order for :func:`lu_solver`: approximate minimum degree of the pattern.

    CasADi's ``Sparsity.amd`` (CSparse's AMD, Amestoy, Davis & Duff 1996) of the symmetrised pattern
    ``S + S^T + I``: a symmetric permutation, so the diagonal stays the diagonal. Structural only (no
    values), hence the same for every point and every branch of the clip.

    Parameters
    ----------
    pattern : casadi.Sparsity
        The structural nonzeros of the matrix to factorise, shape (n, n).

    Returns
    -------
    tuple of int
        The order, a permutation of 0..n-1.
    """
    import casadi as ca

    n = pattern.size1()
    if pattern.size2() != n:
        raise ValueError(f"pattern: expected a square sparsity, got {pattern.size1()} x {pattern.size2()}")
    sym = pattern + pattern.T + ca.Sparsity.diag(n)
    return tuple(int(i) for i in sym.amd())


@functools.cache
def closed_loop_jac_pattern() -> object:
    """The structural nonzeros of J = dX/dx of the continuous closed loop, for every point, branch and regime.

    J of :func:`models.closedloop.rhs` with every input symbolic (the clip's ``mode``, the regime
    ``t_regime`` and the parameters too), so the pattern holds for every step. The Jacobian passed into and
    out of ``heli_cl_rodas5p`` and returned by ``heli_cl_rodas5p_start`` is the vector of J's entries on this
    pattern in its nonzero order (:func:`jac_nonzeros`: CasADi's compressed column storage, column by column,
    rows ascending within a column); its length ``nnz()`` is the ports' size (``HELI_CL_RODAS5P_SIZE_IN_JAC``
    in generated/heli_layout.h).

    Returns
    -------
    casadi.Sparsity
        Shape (11, 11).
    """
    import casadi as ca

    inputs, rhs, _, _ = _symbolic_closed_loop()
    return ca.jacobian(rhs, inputs[1]).sparsity()


@functools.cache
def _symbolic_closed_loop() -> tuple[list[object], object, list[object], list[object]]:
    """The closed loop with every input symbolic: the one expression the pattern and the point function use.

    Returns
    -------
    inputs : list of casadi.SX
        ``[t, x, t_regime, mode, refp, pc, pp, pp_true]``, shapes (1, 11, 1, 2, 6, 30, 14, 14).
    rhs : casadi.SX
        :func:`models.closedloop.rhs` in the branch ``mode`` and the regime of ``t_regime``, shape (11,).
    margin, own : list of casadi.SX
        :func:`models.closedloop.clip_margins` there, 2 each.
    """
    import casadi as ca
    from heli_ptc.models import closedloop, signals
    from heli_ptc.models.backend import CasadiBackend

    tt, xx, tr = ca.SX.sym("t"), ca.SX.sym("x", signals.X.size), ca.SX.sym("t_regime")
    mode = ca.SX.sym("mode", signals.V.size)
    refp, pc = ca.SX.sym("refp", signals.REFP.size), ca.SX.sym("pc", signals.PC.size)
    pp, pp_true = ca.SX.sym("pp", signals.PP.size), ca.SX.sym("pp_true", signals.PP.size)
    rhs = ca.vertcat(*closedloop.rhs(CasadiBackend, tt, xx, refp, pc, pp, pp_true, t_regime=tr, mode=mode))
    margin, own = closedloop.clip_margins(CasadiBackend, tt, xx, refp, pc, pp, pp_true, mode, t_regime=tr)
    return [tt, xx, tr, mode, refp, pc, pp, pp_true], rhs, list(margin), list(own)


def jac_nonzeros(jac: object) -> list[object]:
    """The entries of a closed-loop Jacobian on :func:`closed_loop_jac_pattern`, in its nonzero order.

    Parameters
    ----------
    jac : casadi.SX
        dX/dx, shape (11, 11) (sparse or dense; an entry outside the pattern that is not a zero is an error).

    Returns
    -------
    list of casadi.SX
        ``closed_loop_jac_pattern().nnz()`` scalars (a structural zero of ``jac`` inside the pattern: 0).

    Raises
    ------
    ValueError
        ``jac`` has a nonzero entry outside the pattern.
    """
    import casadi as ca

    pat = closed_loop_jac_pattern()
    jac = ca.SX(jac)
    rows, cols = pat.get_triplet()
    inside = set(zip(rows, cols, strict=True))
    outside = [(i, j) for i, j in zip(*jac.sparsity().get_triplet(), strict=True)
               if (i, j) not in inside and not jac[i, j].is_zero()] if jac.shape == pat.shape else []
    if jac.shape != pat.shape or outside:
        raise ValueError(f"jac: expected a {pat.size1()}x{pat.size2()} Jacobian zero outside "
                         f"closed_loop_jac_pattern(), got {jac.size1()}x{jac.size2()} (nonzero at {outside[:3]})")
    return [jac[i, j] for i, j in zip(rows, cols, strict=True)]


def jac_dense(nz: Sequence[object], n: int) -> list[list[object]]:
    """The n x n matrix with entries ``nz`` on :func:`closed_loop_jac_pattern` (the inverse of :func:`jac_nonzeros`).

    Parameters
    ----------
    nz : sequence
        ``closed_loop_jac_pattern().nnz()`` entries (symbolic or numbers) in the pattern's nonzero order.
    n : int
        Size (11).

    Returns
    -------
    list of lists
        ``m[i][j]``, shape (n, n); 0.0 off the pattern.
    """
    rows, cols = closed_loop_jac_pattern().get_triplet()
    if len(nz) != len(rows):
        raise ValueError(f"nz: expected {len(rows)} Jacobian nonzeros, got {len(nz)}")
    m: list[list[object]] = [[0.0] * n for _ in range(n)]
    for v, i, j in zip(nz, rows, cols, strict=True):
        m[i][j] = v
    return m


@functools.cache
def closed_loop_order() -> tuple[int, ...]:
    """The elimination order of ``E = I/(gamma h) - J`` in ``heli_cl_rodas5p``: :func:`elimination_order` of J.

    Of :func:`closed_loop_jac_pattern` (every input symbolic), so the order holds for every step. Used by the
    export (:func:`closed_loop_step`) and by its 50-digit reference (tools/mpref.py): the pivots, an output,
    depend on the order.

    Returns
    -------
    tuple of int
        A permutation of the 11 state indices (:data:`models.signals.X`).
    """
    return elimination_order(closed_loop_jac_pattern())


def step(tab: Tableau, f: Callable[[object, list[object]], list[object]], f_t: Sequence[object],
         f0: Sequence[object], t: object, h: object, x: Sequence[object],
         solve: Callable[[list[object]], list[object]]) -> tuple[list, list, list]:
    """One step of a Rosenbrock method given the factorised ``E = I/(gamma h) - J``.

    Parameters
    ----------
    tab : Tableau
        The method.
    f : callable
        ``f(t, x) -> list``: the right-hand side (every stage in the regime of the step's start).
    f_t : sequence
        df/dt at (t, x).
    f0 : sequence
        f(t, x).
    t, h : scalar
        Step start and size.
    x : sequence
        State at t.
    solve : callable
        ``solve(b)`` with ``E k = b``.

    Returns
    -------
    x_next : list
        Solution at t + h (order ``tab.order``).
    err : list
        The last k = x_next - (embedded solution).
    stages : list of list
        k_1 .. k_s.
    """
    n = len(x)
    ks: list[list[object]] = []
    arg: list[object] = list(x)
    for i in range(tab.stages):
        if i == 0:
            fi = list(f0)
        else:
            if i < len(tab.a):
                arg = [x[q] + sum((tab.a[i][j] * ks[j][q] for j in range(i)), 0.0) for q in range(n)]
            else:  # a later stage: the previous argument plus the previous k
                arg = [arg[q] + ks[i - 1][q] for q in range(n)]
            fi = f(t + tab.c[i] * h, arg)
        b = [fi[q] + sum((tab.cc[i][j] / h * ks[j][q] for j in range(i)), 0.0) for q in range(n)]
        if tab.d[i] != 0.0:
            b = [b[q] + tab.d[i] * h * f_t[q] for q in range(n)]
        ks.append(solve(b))
    x_next = [arg[q] + ks[-1][q] for q in range(n)]
    return x_next, list(ks[-1]), ks


def dense_terms(tab: Tableau, ks: Sequence[Sequence[object]]) -> list[list[object]]:
    """The dense-output vectors K_m = sum_j tab.dense[m][j] k_j of a step.

    Parameters
    ----------
    tab : Tableau
        The method.
    ks : sequence of sequences
        The step's stages k_1 .. k_s.

    Returns
    -------
    list of list
        One vector per row of ``tab.dense``.
    """
    n = len(ks[0])
    return [[sum((row[j] * ks[j][q] for j in range(len(row)) if row[j] != 0.0), 0.0) for q in range(n)]
            for row in tab.dense]


def dense_eval(theta: float, x: Sequence[float], x_next: Sequence[float],
               terms: Sequence[Sequence[float]]) -> list[float]:
    """The dense output at ``t + theta h`` (see :class:`Tableau`), numerically.

    Parameters
    ----------
    theta : float
        Fraction of the step, in [0, 1].
    x, x_next : sequence of float
        The state at the step's ends.
    terms : sequence of sequences
        :func:`dense_terms` of the step.

    Returns
    -------
    list of float
        The interpolated state.
    """
    out = []
    for q in range(len(x)):
        acc = 0.0
        for m in reversed(range(len(terms))):
            acc = terms[m][q] + theta * acc if m < len(terms) - 1 else terms[m][q]
        out.append((1 - theta) * x[q] + theta * (x_next[q] + (1 - theta) * acc))
    return out


#: The method generated as ``heli_cl_rodas5p`` (harness/src/simulate.c).
METHOD = RODAS5P


@functools.cache
def closed_loop_point_function() -> object:
    """The closed loop at one point in a frozen branch and regime: dX/dt, J's nonzeros, df/dt, margins, own branch.

    ``fun(t, x, t_regime, mode, refp, pc, pp, pp_true) -> [f, jac, f_t, margin, own]``: ``f`` =
    :func:`models.closedloop.rhs` with the clip's branch ``mode`` and the freeze regime of ``t_regime``,
    ``jac`` = df/dx on :func:`closed_loop_jac_pattern` (:func:`jac_nonzeros`), ``f_t`` = df/dt (CasADi's AD),
    ``margin`` and ``own`` = :func:`models.closedloop.clip_margins`. The one definition the step
    (:func:`closed_loop_step`: its stages and its end point) and the start export ``heli_cl_rodas5p_start``
    (``t_regime = t``) evaluate, so that the values a step returns for its end point and the ones a restart
    computes there are the same formula.

    Returns
    -------
    casadi.Function
        SX function; inputs (1, 11, 1, 2, 6, 30, 14, 14), outputs (11, nnz, 11, 2, 2).
    """
    import casadi as ca

    inputs, rhs, margin, own = _symbolic_closed_loop()
    tt, xx = inputs[0], inputs[1]
    jnz = ca.vertcat(*jac_nonzeros(ca.jacobian(rhs, xx)))
    outs = [rhs, jnz, ca.jacobian(rhs, tt), ca.vertcat(*margin), ca.vertcat(*own)]
    return ca.Function("heli_cl_point", inputs, [ca.densify(o) for o in outs],
                       ["t", "x", "t_regime", "mode", "refp", "pc", "pp", "pp_true"],
                       ["f", "jac", "f_t", "margin", "own"])


def closed_loop_step(tab: Tableau, t: object, h: object, x: object, f0: object, jac: object, f_t: object,
                     mode: object, refp: object, pc: object, pp: object, pp_true: object) -> list[object]:
    """One step of a Rosenbrock method on the continuous closed loop, symbolic (CasADi SX).

    Every stage, the Jacobian and f_t use the regime of the freeze time decided
    by the step's start ``t`` (``t_regime = t``, as :func:`models.closedloop.rk4`):
    a step that ends at t_s integrates the live psi up to t_s. The amplifier
    clip's branch is ``mode`` for the whole step (:func:`models.plant.clip_in_mode`):
    the right-hand side, its Jacobian and every stage are those of one smooth
    branch; the driver locates where the branch stops being the clip's own
    (``margin`` < 0) and restarts there (harness/src/simulate.c).

    The step's start values ``f0``, ``jac`` (J = df/dx on :func:`closed_loop_jac_pattern`, its nonzero order)
    and ``f_t`` are inputs, and the same three are outputs at the step's end (``f_next``, ``jac_next``,
    ``f_t_next``), from the one evaluation of :func:`closed_loop_point_function` at (t + h, x_next) that also
    gives ``margin`` and ``own`` (CasADi's common subexpressions share the primal between them): the next step
    takes them unchanged, so a step evaluates the closed loop at the 7 stages after the first and at its end,
    and no longer once more at its start. Regime: the end-point values use ``t_regime = t``, the step's
    start, while the next step's regime is that of its own start t + h; the two are the same side of t_s
    except for the step that lands on t_s, after which the driver restarts (``heli_cl_rodas5p_start`` at t_s,
    frozen psi) and does not use them. The same holds for the clip's branch: after a branch change the driver
    restarts in the new branch.

    Parameters
    ----------
    tab : Tableau
        The method.
    t, h : casadi.SX
        Step start and size (s), scalars.
    x : casadi.SX
        Closed-loop state X at t, shape (11,).
    f0 : casadi.SX
        dX/dt at (t, x) in ``mode``, shape (11,).
    jac : casadi.SX
        dX/dx at (t, x) in ``mode``: the ``closed_loop_jac_pattern().nnz()`` nonzeros (53) in the pattern's order.
    f_t : casadi.SX
        dX/dt's partial derivative in t at (t, x) in ``mode``, shape (11,). (``f0``, ``jac``, ``f_t``: from
        ``heli_cl_rodas5p_start`` at a start or restart, the previous step's ``f_next``, ``jac_next``,
        ``f_t_next`` otherwise.)
    mode : casadi.SX
        The clip's branch per channel (1, -1, 0), shape (2,).
    refp, pc, pp, pp_true : casadi.SX
        Parameters (``pp`` the controller's model, ``pp_true`` the plant: :func:`models.closedloop.rhs`).

    Returns
    -------
    list of casadi.SX
        ``x_next`` (11), ``err`` (11, the last stage k), ``f_next`` (11, dX/dt
        at (t + h, x_next) in the step's regime and mode), the dense-output vectors
        (11 each, :func:`dense_terms`), ``pivot`` (scalar: min over rows of
        ``|u_kk| / max_j |E_kj|``, the smallest pivot of the LU relative to its
        row of E), ``margin`` and ``own`` (2 each: :func:`models.closedloop.clip_margins`
        at (t + h, x_next) in ``mode``), ``jac_next`` (nnz) and ``f_t_next`` (11) at (t + h, x_next) in the
        step's regime and mode.
    """
    import casadi as ca
    from heli_ptc.models import signals

    n = signals.X.size
    fun = closed_loop_point_function()
    jm = jac_dense([jac[k] for k in range(closed_loop_jac_pattern().nnz())], n)
    e = [[(1.0 / (tab.gamma * h) if i == j else 0.0) - jm[i][j] for j in range(n)] for i in range(n)]
    solve, u = lu_solver(e, closed_loop_order())

    def f(ti: object, xi: list[object]) -> list[object]:
        v = fun(ti, ca.vertcat(*xi), t, mode, refp, pc, pp, pp_true)[0]
        return [v[q] for q in range(n)]

    xs = [x[q] for q in range(n)]
    x_next, err, ks = step(tab, f, [f_t[q] for q in range(n)], [f0[q] for q in range(n)], t, h, xs, solve)
    f_next, jac_next, f_t_next, margin_next, own_next = fun(t + h, ca.vertcat(*x_next), t, mode, refp, pc, pp,
                                                            pp_true)
    pivot = None
    for k in range(n):
        # max_j |E_kj| over the row's structural nonzeros only (the same value: the diagonal entry is one
        # of them; about half the fabs/fmax calls of the whole row)
        nz = [e[k][j] for j in range(n) if j == k or not ca.SX(e[k][j]).is_zero()]
        row = ca.fabs(nz[0])
        for entry in nz[1:]:
            row = ca.fmax(row, ca.fabs(entry))
        r = ca.fabs(u[k][k]) / row
        pivot = r if pivot is None else ca.fmin(pivot, r)
    dense = [ca.vertcat(*d) for d in dense_terms(tab, ks)]
    return [ca.vertcat(*x_next), ca.vertcat(*err), f_next, *dense, pivot, margin_next, own_next, jac_next, f_t_next]


def closed_loop_start(t: object, x: object, mode: object, refp: object, pc: object, pp: object,
                      pp_true: object) -> list[object]:
    """What a RODAS step needs at a start or restart (t, x) in ``mode``: ``heli_cl_rodas5p_start``.

    :func:`closed_loop_point_function` at (t, x) with ``t_regime = t``, the regime of a step starting there.

    Parameters
    ----------
    t : casadi.SX
        Time (s), scalar.
    x : casadi.SX
        Closed-loop state X, shape (11,).
    mode : casadi.SX
        The clip's branch per channel, shape (2,).
    refp, pc, pp, pp_true : casadi.SX
        As :func:`closed_loop_step`.

    Returns
    -------
    list of casadi.SX
        ``f`` (11), ``jac`` (nnz, :func:`closed_loop_jac_pattern` order), ``f_t`` (11), ``margin`` (2), ``own`` (2).
    """
    return list(closed_loop_point_function()(t, x, t, mode, refp, pc, pp, pp_true))
