"""The single-precision variant of CasADi's generated C: a documented, mechanical rewrite.

CasADi 3.8.2 has one code-generation option for the real type, ``casadi_real``.
Set to ``"float"`` it changes the declared types only: every constant is still
written as a double literal (``6.2831853071795862e+00``) and every elementary
function is still the double one of libm (``sin``, ``tanh``, ``pow``, ``sqrt``,
``fabs`` inside the ``casadi_fabs`` helper), so each operation that involves one
of them is promoted to double and rounded back (``-Wdouble-promotion`` reports
it). No option of 3.8.2 changes that (``CodeGenerator`` options checked:
``casadi_real``, ``casadi_int``, ``real_min``, ``with_header``, ``with_mem``,
``mex``, ``main``, ``avoid_stack``, ``indent``, ``cpp``, ``verbose``, ``prefix``,
``include_math``, ``infinity``, ``nan``, ``codegen_scalars``...).

:func:`to_float32` therefore rewrites the text CasADi generated with
``casadi_real = "float"``, outside comments and string literals, by three rules:

1. every floating constant (a decimal literal with a ``.`` or an exponent)
   becomes the ``float`` nearest to the double it denotes, written with the
   fewest digits that round-trip and the suffix ``f`` (``6.28318548e+00f``).
   The decimal CasADi prints has 17 significant digits, so it denotes its
   double exactly; the float is that double rounded to nearest (a constant
   such as 2 pi is thus rounded twice, mathematics -> double -> float, which
   can differ from the float nearest the exact value only when the double lies
   within one double ulp of a float midpoint). A constant that does not fit a
   float (overflow, or a non-zero value that would flush to zero) is an error;
2. every call of a libm function of :data:`LIBM_FLOAT` becomes its ``f``
   variant (``tanh`` -> ``tanhf``, ``pow`` -> ``powf``, ``fabs`` -> ``fabsf``,
   also inside CasADi's runtime helpers such as ``casadi_fabs``, whose
   argument and result are ``casadi_real`` = float), except ``sin`` and
   ``cos``, which become the generated :data:`OWN_FUNCTIONS` (``heli_sin_f32``,
   ``heli_cos_f32``: bounded stack and code on the target, the same bits on
   every machine; :mod:`codegen.trig_f32`), and a file that calls them
   includes :data:`OWN_HEADER` after ``<math.h>``;
3. nothing else: integer literals, identifiers, the ``casadi_int`` type and
   the structure stay as CasADi wrote them.

The result is then checked: a call of any double libm function left over, or a
floating constant without the suffix, is an error (:class:`Float32Error`), so a
CasADi version that emits a new function fails at generation rather than
silently promoting. The compile check with ``-Wdouble-promotion
-Wfloat-conversion -Werror`` is tests/test_float32_codegen.py.
"""

from __future__ import annotations

import re

import numpy as np

#: The libm functions CasADi's generated C may call, each with a float
#: variant of the same name plus ``f`` (C99 7.12).
LIBM_FLOAT: tuple[str, ...] = (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh", "atanh",
    "exp", "expm1", "log", "log1p", "log10", "log2", "sqrt", "cbrt", "pow", "hypot", "fabs", "floor", "ceil",
    "round", "trunc", "fmod", "remainder", "fmin", "fmax", "copysign", "erf", "erfc", "lgamma", "tgamma",
    "ldexp", "frexp", "nextafter",
)

#: libm functions replaced by generated float functions (codegen/trig_f32.py), and the header declaring them.
OWN_FUNCTIONS: dict[str, str] = {"sin": "heli_sin_f32", "cos": "heli_cos_f32"}
OWN_HEADER = "heli_trig_f32.h"

# comments and strings pass through unchanged; in code, floating constants and libm calls are rewritten
_TOKEN = re.compile(
    r"(?P<comment>/\*.*?\*/|//[^\n]*)"
    r"|(?P<string>\"(?:\\.|[^\"\\\n])*\"|'(?:\\.|[^'\\\n])*')"
    r"|(?P<float>(?<![\w.])(?:\d+\.\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?P<suffix>[fFlL]?)"
    r"(?![\w.]))"
    r"|(?P<call>\b(?:" + "|".join(LIBM_FLOAT) + r")(?=\s*\())",
    re.S,
)


class Float32Error(ValueError):
    """The generated C cannot be made single precision; the message names the constant or call."""


def float_literal(text: str) -> str:
    """The C float literal nearest to the double a decimal constant denotes.

    Parameters
    ----------
    text : str
        A C floating constant without suffix, e.g. ``"6.2831853071795862e+00"``.

    Returns
    -------
    str
        E.g. ``"6.2831855e+00f"``: the shortest decimal that round-trips the float, suffix ``f``.

    Raises
    ------
    Float32Error
        The value overflows a float or is non-zero and rounds to zero.
    """
    x = float(text)
    with np.errstate(over="ignore", under="ignore"):
        f = np.float32(x)
    if not np.isfinite(f):
        raise Float32Error(f"constant {text}: does not fit a float (|x| > {np.finfo(np.float32).max:.8g})")
    if x != 0.0 and f == 0.0:
        raise Float32Error(f"constant {text}: a non-zero value that rounds to 0 in float")
    return np.format_float_scientific(f, unique=True) + "f"


def _rewrite(m: re.Match[str]) -> str:
    if m.group("comment") is not None or m.group("string") is not None:
        return m.group(0)
    if m.group("float") is not None:
        if m.group("suffix"):
            raise Float32Error(f"constant {m.group(0)}: already has a suffix (not CasADi's output)")
        return float_literal(m.group("float"))
    return OWN_FUNCTIONS.get(m.group("call"), m.group("call") + "f")


def _include_own(text: str) -> str:
    """``text`` with ``#include "OWN_HEADER"`` after its ``#include <math.h>`` when it calls an own function."""
    if not re.search(r"\b(?:" + "|".join(OWN_FUNCTIONS.values()) + r")\s*\(", _code_only(text)):
        return text
    line = "#include <math.h>\n"
    if line not in text:
        raise Float32Error(f"calls {sorted(OWN_FUNCTIONS.values())} but has no '#include <math.h>' to follow")
    return text.replace(line, f'{line}#include "{OWN_HEADER}"\n', 1)


def _code_only(text: str) -> str:
    """``text`` with comments and string literals blanked (for the checks)."""
    return _TOKEN.sub(lambda m: " " if m.group("comment") is not None or m.group("string") is not None
                      else m.group(0), text)


def to_float32(c_text: str) -> str:
    """Rewrite C generated by CasADi with ``casadi_real = float`` into single precision (module docstring).

    Parameters
    ----------
    c_text : str
        Source or header text.

    Returns
    -------
    str
        The text with float constants and float libm calls.

    Raises
    ------
    Float32Error
        A constant that does not fit a float, or a double construct left over: a libm call not in
        :data:`LIBM_FLOAT`'s rewritten form, a floating constant without ``f``, the word ``double``.
    """
    out = _include_own(_TOKEN.sub(_rewrite, c_text))
    code = _code_only(out)
    left = re.findall(r"\b(" + "|".join(LIBM_FLOAT) + r")\s*\(", code)
    if left:
        raise Float32Error(f"double libm call(s) left: {sorted(set(left))}")
    lits = [m.group(0) for m in re.finditer(r"(?<![\w.])(?:\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])",
                                            code)]
    if lits:
        raise Float32Error(f"floating constant(s) without the f suffix left: {lits[:5]}")
    if re.search(r"\bdouble\b", code):
        raise Float32Error("the word 'double' is left in the code (casadi_real must be float)")
    return out
