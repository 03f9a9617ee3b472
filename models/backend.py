"""The few symbolic operations the model needs, for CasADi SX and for SymPy.

The model files are written once against this interface, so that the same
equations build the CasADi graph that is exported to C and the SymPy
expression that is evaluated at 50 digits to bound the C's rounding error.
Differentiation is the backend's own (CasADi ``jacobian`` / SymPy ``diff``),
never typed by hand.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import sympy as sp

Expr = Any  # a casadi.SX or a sympy.Expr


class CasadiBackend:
    """CasADi SX operations."""

    name = "casadi"

    @staticmethod
    def sym(name: str, n: int = 1) -> ca.SX:
        """Column of ``n`` fresh symbols, shape (n, 1)."""
        return ca.SX.sym(name, n)

    @staticmethod
    def scalar(name: str) -> ca.SX:
        """One fresh scalar symbol."""
        return ca.SX.sym(name)

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    tanh = staticmethod(ca.tanh)
    fmin = staticmethod(ca.fmin)
    fmax = staticmethod(ca.fmax)

    @staticmethod
    def pow(x: Expr, y: Expr) -> Expr:
        """``x ** y``."""
        return ca.power(x, y)

    @staticmethod
    def if_else(cond: Expr, a: Expr, b: Expr) -> Expr:
        """``a`` where ``cond`` else ``b`` (both evaluated; unselected is masked)."""
        return ca.if_else(cond, a, b)

    @staticmethod
    def lt(a: Expr, b: Expr) -> Expr:
        """``a < b``."""
        return a < b

    @staticmethod
    def eq(a: Expr, b: Expr) -> Expr:
        """``a == b``."""
        return a == b

    @staticmethod
    def diff(expr: Expr, var: Expr) -> Expr:
        """Partial derivative of a scalar ``expr`` with respect to symbol ``var``."""
        return ca.jacobian(expr, var)

    @staticmethod
    def vec(items: list[Expr]) -> ca.SX:
        """Stack scalars into a column, shape (n, 1)."""
        return ca.vertcat(*items)

    @staticmethod
    def subs(expr: Expr, pairs: list[tuple[Expr, Expr]]) -> Expr:
        """Substitute symbols by expressions, simultaneously."""
        syms = ca.vertcat(*[p[0] for p in pairs])
        vals = ca.vertcat(*[p[1] for p in pairs])
        return ca.substitute(expr, syms, vals)


class SympyBackend:
    """SymPy operations (for the 50-digit reference and independent checks)."""

    name = "sympy"

    @staticmethod
    def sym(name: str, n: int = 1) -> list[sp.Symbol]:
        """List of ``n`` real symbols ``name_0 .. name_{n-1}``."""
        return [sp.Symbol(f"{name}_{i}", real=True) for i in range(n)]

    @staticmethod
    def scalar(name: str) -> sp.Symbol:
        """One fresh real scalar symbol."""
        return sp.Symbol(name, real=True)

    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)
    tanh = staticmethod(sp.tanh)

    @staticmethod
    def fmin(a: Expr, b: Expr) -> Expr:
        """Minimum, as a Piecewise so that lambdify keeps it exact."""
        return sp.Piecewise((a, sp.Le(a, b)), (b, True))

    @staticmethod
    def fmax(a: Expr, b: Expr) -> Expr:
        """Maximum, as a Piecewise."""
        return sp.Piecewise((a, sp.Ge(a, b)), (b, True))

    @staticmethod
    def pow(x: Expr, y: Expr) -> Expr:
        """``x ** y``."""
        return x**y

    @staticmethod
    def if_else(cond: Expr, a: Expr, b: Expr) -> Expr:
        """``a`` where ``cond`` else ``b``."""
        return sp.Piecewise((a, cond), (b, True))

    @staticmethod
    def lt(a: Expr, b: Expr) -> Expr:
        """``a < b``."""
        return sp.Lt(a, b)

    @staticmethod
    def eq(a: Expr, b: Expr) -> Expr:
        """``a == b``."""
        return sp.Eq(a, b)

    @staticmethod
    def diff(expr: Expr, var: Expr) -> Expr:
        """Partial derivative of ``expr`` with respect to symbol ``var``."""
        return sp.diff(expr, var)

    @staticmethod
    def vec(items: list[Expr]) -> list[Expr]:
        """Keep a list of scalars."""
        return list(items)

    @staticmethod
    def subs(expr: Expr, pairs: list[tuple[Expr, Expr]]) -> Expr:
        """Substitute symbols by expressions, simultaneously."""
        return expr.subs(dict(pairs), simultaneous=True)


Backend = type[CasadiBackend] | type[SympyBackend]
