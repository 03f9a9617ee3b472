"""50-digit reference evaluation of the exported functions (SymPy + mpmath).

The model equations of :mod:`heli_ptc.models` are built with
:class:`models.backend.SympyBackend` (the very same source that builds the
CasADi graph that is exported to C), lambdified for ``mpmath`` and evaluated
at ``mp.dps = 50``. Numeric literals of the model (e.g. ``math.pi`` in the
reference) are carried over exactly as the doubles the C uses, so the
reference is the exact value of the *double-parameterised* mathematics, and
the difference to the C is pure rounding error.

For the RK4 exports (``heli_plant_rk4``, ``heli_cl_rk4``) the four RK4
stages are composed in mpmath around the lambdified right-hand side rather
than built as one giant expression.

Examples
--------
>>> ref = MpReference()                                        # doctest: +SKIP
>>> outs = ref("heli_reference", [1.0, refp])                  # doctest: +SKIP
>>> [float(x) for x in outs[0]]                                # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import mpmath
import numpy as np
import sympy as sp
from heli_ptc.codegen.exports import EXPORTS, Export, by_name
from heli_ptc.models import closedloop, controller, plant, reference, rosenbrock, sampled, scenario, signals, timing
from heli_ptc.models import estimator as kf
from heli_ptc.models.backend import SympyBackend

#: Working precision of the reference (decimal digits).
DPS = 50


class IfElseMP(sp.Function):
    """Unevaluated ``c ? a : b`` with a numeric 0/1 condition ``c`` (both branches kept).

    :class:`models.backend.SympyBackend` expresses the selectors with
    ``Piecewise``; nested under ``fmin``/``fmax`` (the amplifier clip of the
    input-path selection) SymPy's ``piecewise_fold`` expands them
    combinatorially and building the controller does not finish in minutes.
    These opaque functions keep the same semantics at linear cost.
    """

    nargs = 3

    @classmethod
    def eval(cls, c: sp.Expr, a: sp.Expr, b: sp.Expr) -> sp.Expr | None:
        """Select a branch once the condition is a number (lazy numeric evaluation)."""
        if c.is_Number:
            return a if c != 0 else b
        return None

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        """Derivative with respect to argument ``argindex`` (1-based)."""
        c = self.args[0]
        if argindex == 1:
            return sp.S.Zero
        if argindex == 2:
            return IfElseMP(c, sp.S.One, sp.S.Zero)
        return IfElseMP(c, sp.S.Zero, sp.S.One)


class LtMP(sp.Function):
    """Unevaluated ``1 if a < b else 0`` (piecewise constant: derivative 0)."""

    nargs = 2

    @staticmethod
    def _cmp(a: sp.Expr, b: sp.Expr) -> bool:
        return bool(a < b)

    @classmethod
    def eval(cls, a: sp.Expr, b: sp.Expr) -> sp.Expr | None:
        """0 or 1 once both sides are numbers."""
        if a.is_Number and b.is_Number:
            return sp.S.One if cls._cmp(a, b) else sp.S.Zero
        return None

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        """Zero almost everywhere."""
        return sp.S.Zero


class LeMP(LtMP):
    """Unevaluated ``1 if a <= b else 0``."""

    @staticmethod
    def _cmp(a: sp.Expr, b: sp.Expr) -> bool:
        return bool(a <= b)


class EqMP(LtMP):
    """Unevaluated ``1 if a == b else 0``."""

    @staticmethod
    def _cmp(a: sp.Expr, b: sp.Expr) -> bool:
        # not ``a == b``: SymPy >= 1.13 has Float(1.0) == Integer(1) False (structural)
        return bool(a <= b) and bool(b <= a)


class S(SympyBackend):
    """:class:`SympyBackend` with opaque selectors (see :class:`IfElseMP`); all else inherited."""

    name = "sympy-mp"

    @staticmethod
    def fmin(a: Any, b: Any) -> Any:
        """Minimum."""
        return IfElseMP(LeMP(a, b), a, b)

    @staticmethod
    def fmax(a: Any, b: Any) -> Any:
        """Maximum."""
        return IfElseMP(LeMP(b, a), a, b)

    @staticmethod
    def if_else(cond: Any, a: Any, b: Any) -> Any:
        """``a`` where ``cond`` (0/1) else ``b``."""
        return IfElseMP(cond, a, b)

    @staticmethod
    def lt(a: Any, b: Any) -> Any:
        """``a < b`` as 0/1."""
        return LtMP(a, b)

    @staticmethod
    def eq(a: Any, b: Any) -> Any:
        """``a == b`` as 0/1."""
        return EqMP(a, b)


_MP_FUNCS = {
    "IfElseMP": lambda c, a, b: a if c else b,
    "LtMP": lambda a, b: 1 if a < b else 0,
    "LeMP": lambda a, b: 1 if a <= b else 0,
    "EqMP": lambda a, b: 1 if a == b else 0,
}

_MpFn = Callable[..., list[Any]]


def _symbols(e: Export) -> list[list[sp.Symbol]]:
    """One list of real SymPy symbols per input port of ``e``."""
    return [S.sym(p.name, p.size) for p in e.inputs]


def _lambdify(args: list[list[sp.Symbol]], exprs: list[Any]) -> _MpFn:
    """Lambdify ``exprs`` (flat list) of the flattened ``args`` for mpmath."""
    flat = [s for a in args for s in a]
    return sp.lambdify(flat, exprs, modules=[_MP_FUNCS, "mpmath"], cse=True)


class MpReference:
    """Lazily built 50-digit evaluators of every export.

    Parameters
    ----------
    dps : int
        Decimal digits of the mpmath evaluation.
    """

    def __init__(self, dps: int = DPS) -> None:
        self.dps = dps
        self._fns: dict[str, Callable[[list[list[Any]]], list[list[Any]]]] = {}
        self._point: tuple[Callable[..., list[Any]], Callable[..., tuple[list[Any], ...]]] | None = None

    # -- construction -------------------------------------------------------------------------
    def _build(self, name: str) -> Callable[[list[list[Any]]], list[list[Any]]]:
        e = by_name(name)
        sizes = [p.size for p in e.outputs]
        if name == "heli_plant_rk4":
            rhs = self._build("heli_plant_rhs")

            def plant_rk4(a: list[list[Any]]) -> list[list[Any]]:
                (dt,), z, v, pp = a
                return [_rk4(lambda _t, zz: rhs([zz, v, pp])[0], mpmath.mpf(0), dt, z)]

            return plant_rk4
        if name == "heli_cl_rk4":
            # the closed-loop rhs with the freeze regime decided by the step's start (as the export)
            e_rhs = by_name("heli_cl_rhs")
            rargs = _symbols(e_rhs) + [S.sym("t_regime", 1)]
            t_s, x_s, refp_s, pc_s, pp_s, ppt_s, tr_s = rargs
            rexprs = closedloop.rhs(S, t_s[0], x_s, refp_s, pc_s, pp_s, ppt_s, t_regime=tr_s[0])
            rfn = _lambdify(rargs, [sp.sympify(o) for o in rexprs])

            def cl_rk4(a: list[list[Any]]) -> list[list[Any]]:
                (t,), (dt,), x, refp, pc, pp, ppt = a
                return [_rk4(lambda tt, xx: list(rfn(tt, *xx, *refp, *pc, *pp, *ppt, t)), t, dt, x)]

            return cl_rk4
        if name == "heli_cl_rodas5p":
            return self._cl_rodas5p()
        if name == "heli_cl_rodas5p_start":
            return self._cl_rodas5p_start()
        if name == "heli_kf_predict":
            rhs_e = _symbols(by_name("heli_kf_predict"))
            _h, xh_s, v_s, pp_s = rhs_e
            kf_rhs = _lambdify([xh_s, v_s, pp_s], [sp.sympify(o) for o in kf.model_rhs(S, xh_s, v_s, pp_s)])

            def kf_predict(a: list[list[Any]]) -> list[list[Any]]:
                (h,), xh, v, pp = a
                return [_rk4(lambda _t, xx: list(kf_rhs(*xx, *v, *pp)), mpmath.mpf(0), h, xh)]

            return kf_predict
        if name in ("heli_kf_setup", "heli_kf_riccati"):
            return lambda a: self._kf_lazy(name, a)
        if name == "heli_sampled_step":
            return self._sampled_step
        if name == "heli_sampled_jac":
            return self._sampled_jac
        args = _symbols(e)
        if name == "heli_reference":
            outs = reference.reference(S, args[0][0], args[1])
        elif name == "heli_ctrl_step":
            t, z, r, est, pc, pp = args
            c = controller.controller(S, t[0], z, r, est, pc, pp)
            outs = [x for k in ("u", "hu", "v_cmd", "v", "est_dot", "diag") for x in c[k]]
        elif name == "heli_plant_rhs":
            outs = plant.rhs(S, *args)
        elif name == "heli_cl_rhs":
            t, x, refp, pc, pp, ppt = args
            outs = closedloop.rhs(S, t[0], x, refp, pc, pp, ppt)
        elif name == "heli_cl_clip":
            t, x, mode, refp, pc, pp, ppt = args
            margin, own = closedloop.clip_margins(S, t[0], x, refp, pc, pp, ppt, mode)
            outs = list(closedloop.rhs(S, t[0], x, refp, pc, pp, ppt, mode=mode)) + list(margin) + list(own)
        elif name == "heli_psi":
            t, pc = args
            outs = list(timing.psi_frozen(S, t[0], *signals.PC.pick(pc, "tp", "ts", "psi_kind", "psi_m")))
        elif name == "heli_velfilt_coeffs":
            (wc,), (zeta,), (period,) = args
            outs = sampled.velfilt_coefficients(wc, zeta, period)
        elif name == "heli_kf_correct":
            xpost, innov = kf.correct(*args)
            outs = xpost + innov
        elif name == "heli_kf_input_gain":
            outs = kf.input_gain(S, args[0])
        elif name == "heli_kf_mismatch":
            outs = kf.mismatch_step(*args)
        elif name == "heli_scenario_vectors":
            o = scenario.to_vectors(S, args[0])
            outs = [x for k in scenario.TARGETS for x in o[k]]
        else:
            raise KeyError(name)
        fn = _lambdify(args, [sp.sympify(o) for o in outs])

        def evaluate(a: list[list[Any]]) -> list[list[Any]]:
            flat = fn(*[x for port in a for x in port])
            res, k = [], 0
            for n in sizes:
                res.append(list(flat[k:k + n]))
                k += n
            return res

        return evaluate

    def _cl_point(self) -> tuple[Callable[..., list[Any]], Callable[..., tuple[list[Any], ...]]]:
        """The closed loop at one point in a frozen branch and regime (models/rosenbrock.py closed_loop_point_function).

        Returns ``(g, point)``: ``g(t, x, t_regime, mode, refp, pc, pp, ppt) -> f + margin + own`` lambdified
        from the models, and ``point(...) -> (f, jac, f_t, margin, own)`` with the Jacobian's nonzeros (the
        pattern's order) and df/dt (CasADi's AD in the export) by 50-digit central differences of ``g``
        (step 10^-(dps/2) relative: error far below a double's ulp; the frozen branch and regime make the
        right-hand side smooth there). Built once, shared by the step and its start.
        """
        if self._point is not None:
            return self._point
        e_clip = by_name("heli_cl_clip")
        rargs = _symbols(e_clip) + [S.sym("t_regime", 1)]
        t_s, x_s, m_s, refp_s, pc_s, pp_s, ppt_s, tr_s = rargs
        margin, own = closedloop.clip_margins(S, t_s[0], x_s, refp_s, pc_s, pp_s, ppt_s, m_s, t_regime=tr_s[0])
        exprs = list(closedloop.rhs(S, t_s[0], x_s, refp_s, pc_s, pp_s, ppt_s, t_regime=tr_s[0], mode=m_s))
        fn = _lambdify(rargs, [sp.sympify(o) for o in exprs + list(margin) + list(own)])
        n = signals.X.size
        rows, cols = rosenbrock.closed_loop_jac_pattern().get_triplet()

        def g(tt: Any, xx: list[Any], tr: Any, mode: list[Any], refp: list[Any], pc: list[Any], pp: list[Any],
              ppt: list[Any]) -> list[Any]:
            return list(fn(tt, *xx, *mode, *refp, *pc, *pp, *ppt, tr))

        def point(tt: Any, xx: list[Any], tr: Any, *par: list[Any]) -> tuple[list[Any], ...]:
            eps = mpmath.mpf(10) ** (-(self.dps // 2))
            jac = [[mpmath.mpf(0)] * n for _ in range(n)]
            for j in range(n):
                d = eps * max(1, abs(xx[j]))
                xp, xm = list(xx), list(xx)
                xp[j] += d
                xm[j] -= d
                fp, fm = g(tt, xp, tr, *par)[:n], g(tt, xm, tr, *par)[:n]
                for i in range(n):
                    jac[i][j] = (fp[i] - fm[i]) / (2 * d)
            d = eps * max(1, abs(tt))
            fp, fm = g(tt + d, xx, tr, *par)[:n], g(tt - d, xx, tr, *par)[:n]
            f_t = [(fp[i] - fm[i]) / (2 * d) for i in range(n)]
            mid = g(tt, xx, tr, *par)
            jnz = [jac[i][j] for i, j in zip(rows, cols, strict=True)]
            return mid[:n], jnz, f_t, mid[n:n + 2], mid[n + 2:]

        self._point = (g, point)
        return self._point

    def _cl_rodas5p_start(self) -> Callable[[list[list[Any]]], list[list[Any]]]:
        """heli_cl_rodas5p_start at ``dps`` digits: :meth:`_cl_point` at (t, x) with ``t_regime = t``."""
        _, point = self._cl_point()

        def start(a: list[list[Any]]) -> list[list[Any]]:
            (t,), x, mode, refp, pc, pp, ppt = a
            return list(point(t, list(x), t, mode, refp, pc, pp, ppt))

        return start

    def _cl_rodas5p(self) -> Callable[[list[list[Any]]], list[list[Any]]]:
        """heli_cl_rodas5p at ``dps`` digits: the step formula of models/rosenbrock.py evaluated in mpmath.

        The right-hand side (branch ``mode``, regime of the step's start), the margins and the own branch
        are lambdified from the models (:meth:`_cl_point`); J (the ``jac`` input's nonzeros on the pattern) and
        df/dt are the step's inputs, as in the export; the end point's J and df/dt (``jac_next``,
        ``f_t_next``) by 50-digit central differences there; the LU, the stages and the dense terms are the
        same generic functions the export is built from (:func:`models.rosenbrock.lu_solver`,
        :func:`~models.rosenbrock.step`, :func:`~models.rosenbrock.dense_terms`), with the tableau's double
        coefficients.
        """
        tab = rosenbrock.METHOD
        g, point = self._cl_point()
        n = signals.X.size

        def cl_rodas5p(a: list[list[Any]]) -> list[list[Any]]:
            (t,), (h,), x, f0, jnz, f_t, mode, refp, pc, pp, ppt = a
            par = (mode, refp, pc, pp, ppt)

            def f(tt: Any, xx: list[Any]) -> list[Any]:
                return g(tt, xx, t, *par)[:n]

            jac = rosenbrock.jac_dense(jnz, n)
            e = [[(1 / (mpmath.mpf(tab.gamma) * h) if i == j else 0) - jac[i][j] for j in range(n)]
                 for i in range(n)]
            solve, u = rosenbrock.lu_solver(e, rosenbrock.closed_loop_order())
            x_next, err, ks = rosenbrock.step(tab, f, f_t, f0, t, h, list(x), solve)
            f_next, jac_next, f_t_next, margin, own = point(t + h, x_next, t, *par)
            pivot = min(abs(u[k][k]) / max(abs(v) for v in e[k]) for k in range(n))
            return [x_next, err, f_next, *rosenbrock.dense_terms(tab, ks), [pivot], margin, own, jac_next, f_t_next]

        return cl_rodas5p

    def _kf_lazy(self, name: str, a: list[list[Any]]) -> list[list[Any]]:
        """heli_kf_setup / heli_kf_riccati by lazy numeric SymPy at ``dps`` digits.

        The 12x12 Van Loan exponential is far too big as one expression; the linearisation is
        still differentiated symbolically.
        """
        fl = [[sp.Float(x, self.dps) for x in port] for port in a]
        if name == "heli_kf_setup":
            pp, (period,), (q_acc,), (q_dist,), (cp,), (cy,) = fl
            ad, qdisc = kf.discretise(S, pp, period, q_acc, q_dist)
            outs = [kf.flat(ad), kf.flat(qdisc), kf.measurement_noise(cp, cy)]
        else:
            p_next, gain, delta, conv = kf.riccati_step(S, *fl)
            outs = [p_next, gain, [delta], [conv]]
        return [[_to_mpf(x, self.dps) for x in o] for o in outs]

    def _sampled_step(self, a: list[list[Any]]) -> list[list[Any]]:
        """heli_sampled_step by lazy numeric SymPy at ``dps`` digits.

        The ten plant RK4 sub-steps make one symbolic expression far too big,
        so :func:`models.sampled.step` runs on SymPy Floats of ``dps`` digits:
        every operation evaluates at once, the controller's derivatives are
        still taken symbolically on its placeholder symbols.
        """
        fl = [[sp.Float(x, self.dps) for x in port] for port in a]
        (t,), (period,), s, refp, pc, pp, pp_true, fc, (sensing,) = fl
        s_next, v_cmd = sampled.step(S, t, period, s, refp, pc, pp, pp_true, fc, sensing)
        return [[_to_mpf(x, self.dps) for x in s_next], [_to_mpf(x, self.dps) for x in v_cmd]]

    def _sampled_jac(self, a: list[list[Any]]) -> list[list[Any]]:
        """heli_sampled_jac by central differences of the 50-digit sampled step.

        Step h = 1e-20 max(1, |s_j|): the truncation error (h^2 times the third
        derivative) and the rounding error (1e-50 / h) are both about 1e-30
        relative, far below double precision. Column-major 8x8 over
        ``sampled.FAST``.
        """
        s = list(a[2])
        fast = list(sampled.FAST)
        cols = []
        for j in fast:
            h = mpmath.mpf(10) ** -20 * max(mpmath.mpf(1), abs(s[j]))
            sp_, sm_ = list(s), list(s)
            sp_[j] += h
            sm_[j] -= h
            fp = self._sampled_step([a[0], a[1], sp_, *a[3:]])[0]
            fm = self._sampled_step([a[0], a[1], sm_, *a[3:]])[0]
            cols.append([(fp[i] - fm[i]) / (2 * h) for i in fast])
        return [[x for col in cols for x in col]]

    def function(self, name: str) -> Callable[[list[list[Any]]], list[list[Any]]]:
        """The mpmath evaluator of an export (built on first use).

        Parameters
        ----------
        name : str
            Export name, one of :data:`codegen.exports.EXPORTS`.

        Returns
        -------
        callable
            Takes one list of mpf per input port, returns one list of mpf per
            output port.
        """
        if name not in self._fns:
            self._fns[name] = self._build(name)
        return self._fns[name]

    # -- evaluation ---------------------------------------------------------------------------
    def __call__(self, name: str, inputs: Sequence[float | Sequence[float] | np.ndarray]) -> list[list[Any]]:
        """Evaluate an export at one point with ``dps`` digits.

        Parameters
        ----------
        name : str
            Export name.
        inputs : sequence
            One value (scalar or array of the port's size) per input port,
            as doubles; they are converted to mpf exactly.

        Returns
        -------
        list of list of mpmath.mpf
            One list per output port, of the port's size.
        """
        e = by_name(name)
        if len(inputs) != len(e.inputs):
            raise TypeError(f"{name}: expected {len(e.inputs)} inputs, got {len(inputs)}")
        a = []
        for port, val in zip(e.inputs, inputs, strict=True):
            v = np.asarray(val, dtype=float).ravel()
            if v.size != port.size:
                raise ValueError(f"{name}: input {port.name} needs {port.size} values, got {v.size}")
            a.append([mpmath.mpf(float(x)) for x in v])
        with mpmath.workdps(self.dps):
            return self.function(name)(a)

    def evaluate_many(self, name: str, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Evaluate at many points; results as object arrays of mpf.

        Parameters
        ----------
        name : str
            Export name.
        inputs : sequence of ndarray
            One array per input port, each of shape (N, port size).

        Returns
        -------
        list of ndarray
            One object array of mpf per output port, shape (N, port size).
        """
        n = inputs[0].shape[0]
        e = by_name(name)
        out = [np.empty((n, p.size), dtype=object) for p in e.outputs]
        for i in range(n):
            res = self(name, [np.asarray(a)[i] for a in inputs])
            for k, r in enumerate(res):
                out[k][i, :] = r
        return out


def _to_mpf(x: Any, dps: int) -> Any:
    """A numeric SymPy value as mpf (fails loudly if anything symbolic is left)."""
    v = sp.sympify(x)
    if not v.is_Number:
        raise TypeError(f"not a number: {v}")
    return mpmath.mpf(sp.Float(v, dps)._to_mpmath(mpmath.mp.prec))


def _rk4(f: Callable[[Any, list[Any]], list[Any]], t: Any, dt: Any, x: list[Any]) -> list[Any]:
    """Classical RK4 step in mpmath, the stage formulas of :func:`models.closedloop.rk4`."""
    n = len(x)
    two = mpmath.mpf(2)
    k1 = f(t, x)
    k2 = f(t + dt / two, [x[i] + dt / two * k1[i] for i in range(n)])
    k3 = f(t + dt / two, [x[i] + dt / two * k2[i] for i in range(n)])
    k4 = f(t + dt, [x[i] + dt * k3[i] for i in range(n)])
    return [x[i] + dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(n)]


def ulp(x: np.ndarray) -> np.ndarray:
    """Unit in the last place of doubles: ``spacing(|x|)``, shape as ``x``."""
    return np.spacing(np.abs(np.asarray(x, dtype=float)))


def ulp_error(c: np.ndarray, exact: np.ndarray, scale: np.ndarray | float) -> np.ndarray:
    """Robust error of doubles against a high-precision value, in ulps.

    ``|c - exact| / ulp(max(|exact|, scale))``: a relative error in units of
    the double spacing, floored at ``scale`` so that values that cancel to
    (nearly) zero are measured against the magnitude of the quantity rather
    than against their own tiny size.

    Parameters
    ----------
    c : ndarray of float, shape (N, m)
        The double results.
    exact : ndarray of mpf (object), shape (N, m)
        The reference values.
    scale : float or ndarray, broadcastable to (N, m)
        Magnitude floor (same unit as the output).

    Returns
    -------
    ndarray of float, shape (N, m)
        Error in ulps (computed in mpmath, then rounded to double).
    """
    c = np.asarray(c, dtype=float)
    ex = np.asarray(exact, dtype=object)
    diff = np.array([[float(abs(mpmath.mpf(float(ci)) - ei)) for ci, ei in zip(cr, er, strict=True)]
                     for cr, er in zip(c, ex, strict=True)]).reshape(c.shape)
    mag = np.maximum(np.abs(ex.astype(float)), np.broadcast_to(scale, c.shape))
    return diff / ulp(mag)


__all__ = ["DPS", "EXPORTS", "MpReference", "ulp", "ulp_error"]
