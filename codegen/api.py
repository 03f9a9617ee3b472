"""The typed C boundary of the generated code: ``generated/heli_api.h`` and ``heli_api.c``.

For every export of :data:`codegen.exports.EXPORTS` (acados-style):

- ``heli_<name>_in`` / ``heli_<name>_out``: structs with one named, sized
  field per port (a scalar port is a ``double``, a vector port a
  ``double[HELI_N<VEC>]``);
- ``int heli_<name>_eval(const heli_<name>_in *in, heli_<name>_out *out)``:
  calls the CasADi function with its work arrays on the stack, sized by
  CasADi's own ``<name>_SZ_*`` macros (no heap); returns CasADi's status
  (0 = success).

Also generated: ``heli_api_layout_check`` (every port of every export: a
dense column of the struct field's size and the expected name, and the work
sizes CasADi's ``_work`` reports), the slot names of every vector
(``heli_names_<VEC>``), and ``heli_csv_fill`` (one trajectory CSV row from its
sources, :data:`models.signals.CSV`). The harness calls only these.
"""

from __future__ import annotations

from dataclasses import dataclass

from heli_ptc.codegen.exports import EXPORTS, PERIOD_EXPORTS, Export, Port, by_name
from heli_ptc.models import scenario, signals

#: Every vector layout with a size macro in heli_layout.h.
VECTORS: tuple[signals.Vector, ...] = signals.ALL + (scenario.KV,)
_BY_KEY = {v.key: v for v in VECTORS}


@dataclass(frozen=True)
class Variant:
    """One precision of the typed boundary.

    Parameters
    ----------
    precision : str
        ``"float64"`` or ``"float32"`` (manifest, banners).
    real : str
        C type of every port (``double``, ``float``).
    suffix : str
        Added to every export's C name and to the API's symbols (``""``, ``"_f32"``).
    exports : tuple of Export
        The exports of the variant.
    """

    precision: str
    real: str
    suffix: str
    exports: tuple[Export, ...]

    @property
    def api(self) -> str:
        """Stem of the API files and prefix of its symbols (``heli_api``, ``heli_api_f32``)."""
        return "heli_api" + self.suffix

    def cname(self, e: Export) -> str:
        """C name of export ``e`` in this variant."""
        return e.name + self.suffix

    def stem(self, e: Export) -> str:
        """Stem of the generated ``.c``/``.h`` pair holding ``e`` in this variant."""
        return e.file + self.suffix


#: The double boundary (generated/): every export.
FLOAT64 = Variant("float64", "double", "", EXPORTS)
#: The single-precision boundary (generated/heli_api_f32.h, files and names with the suffix _f32): the exports of a
#: control period.
FLOAT32 = Variant("float32", "float", "_f32", tuple(by_name(n) for n in PERIOD_EXPORTS))


def _field(p: Port, real: str = "double") -> str:
    """C declaration of a port's struct field."""
    if p.size == 1 and p.layout not in _BY_KEY:
        return f"{real} {p.name};"
    size = f"HELI_N{p.layout}" if p.layout in _BY_KEY and _BY_KEY[p.layout].size == p.size else str(p.size)
    return f"{real} {p.name}[{size}];"


def _ptr(p: Port, obj: str) -> str:
    return f"&{obj}->{p.name}" if p.size == 1 and p.layout not in _BY_KEY else f"{obj}->{p.name}"


def _struct(e: Export, ports: tuple[Port, ...], kind: str, var: Variant = FLOAT64) -> list[str]:
    n = var.cname(e)
    lines = [f"/* {n} {kind}s: {e.doc} */", "typedef struct {"]
    for p in ports:
        lines.append(f"  {_field(p, var.real):<28} /* {p.layout}: {p.doc} */")
    lines.append(f"}} {n}_{kind};")
    return lines


def header(banner: str) -> str:
    """Text of ``heli_api.h``.

    Parameters
    ----------
    banner : str
        The "generated, do not edit" banner.

    Returns
    -------
    str
        Header text.
    """
    lines = [banner, "#ifndef HELI_API_H", "#define HELI_API_H", "", "#include <stddef.h>", "",
             '#include "heli_layout.h"', ""]
    for e in EXPORTS:
        lines += _struct(e, e.inputs, "in") + _struct(e, e.outputs, "out")
        lines.append(f"/* {e.name}: {e.doc}. Returns 0 on success (CasADi's status otherwise). */")
        lines.append(f"int {e.name}_eval(const {e.name}_in *in, {e.name}_out *out);")
        lines.append("/* Index of the first output port holding a NaN or Inf, or -1 (SAFETY checks). */")
        lines.append(f"int {e.name}_out_nonfinite(const {e.name}_out *out);")
        lines.append("")
    lines += [
        "/* Check every port of every generated function against the structs above (dense column of the",
        " * field's size, the port's name) and the work sizes against CasADi's _work query. Returns 0, or -1",
        " * with a message naming the function, the port and what to run. */",
        "int heli_api_layout_check(char *msg, size_t len);", "",
        *_mismatch_decl("heli_api"),
        "/* Slot names of every vector (models/signals.py). */"]
    for v in VECTORS:
        lines.append(f"extern const char *const heli_names_{v.key}[HELI_N{v.key}];")
    lines += ["",
              "/* One trajectory CSV row (models/signals.py CSV, header HELI_CSV_HEADER) from its sources:",
              " * t, X(t) (the state the law saw and the estimates it used), the reference and the law's outputs. */",
              "void heli_csv_fill(double row[HELI_NCSV], double t, const double x[HELI_NX], "
              "const heli_reference_out *ref, const heli_ctrl_step_out *ctrl);",
              "/* Only the columns of t and of the plant state z (for a row before the law ran; others untouched). */",
              "void heli_csv_fill_state(double row[HELI_NCSV], double t, const double z[HELI_NZ]);",
              "", "#endif /* HELI_API_H */"]
    return "\n".join(lines) + "\n"


def _eval(e: Export, var: Variant = FLOAT64) -> list[str]:
    n = var.cname(e)
    lines = [f"int {n}_eval(const {n}_in *in, {n}_out *out) {{",
             f"  const casadi_real *arg[HELI_API_MAX1({n}_SZ_ARG)];",
             f"  casadi_real *res[HELI_API_MAX1({n}_SZ_RES)];",
             f"  casadi_int iw[HELI_API_MAX1({n}_SZ_IW)];",
             f"  casadi_real w[HELI_API_MAX1({n}_SZ_W)];"]
    for i, p in enumerate(e.inputs):
        lines.append(f"  arg[{i}] = {_ptr(p, 'in')};")
    for i, p in enumerate(e.outputs):
        lines.append(f"  res[{i}] = {_ptr(p, 'out')};")
    lines += [f"  return {n}(arg, res, iw, w, 0);", "}", ""]
    lines.append(f"int {n}_out_nonfinite(const {n}_out *out) {{")
    for i, p in enumerate(e.outputs):
        if p.size == 1 and p.layout not in _BY_KEY:
            lines.append(f"  if (!isfinite(out->{p.name})) return {i};")
        else:
            lines.append(f"  if ({var.api}_nonfinite(out->{p.name}, sizeof out->{p.name} / sizeof({var.real}))) "
                         f"return {i};")
    lines += ["  return -1;", "}", ""]
    return lines


def _check_table(var: Variant = FLOAT64) -> list[str]:
    lines = ["typedef struct {", "  const char *name;", "  casadi_int (*n_in)(void), (*n_out)(void);",
             "  const casadi_int *(*sp_in)(casadi_int), *(*sp_out)(casadi_int);",
             "  const char *(*name_in)(casadi_int), *(*name_out)(casadi_int);",
             "  int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);",
             "  casadi_int sz[4];", "  int nin, nout;", "  const char *const *in_names, *const *out_names;",
             "  const int *in_sizes, *out_sizes;", f"}} {var.api}_fn;", ""]
    for e in var.exports:
        n = var.cname(e)
        for kind, ports in (("in", e.inputs), ("out", e.outputs)):
            obj = f"(({n}_{kind} *)0)"
            sizes = ", ".join(f"(int)(sizeof {obj}->{p.name} / sizeof({var.real}))" for p in ports)
            names = ", ".join(f'"{p.name}"' for p in ports)
            lines.append(f"static const int {n}_{kind}_sizes[{len(ports)}] = {{{sizes}}};")
            lines.append(f"static const char *const {n}_{kind}_names[{len(ports)}] = {{{names}}};")
    lines += ["", f"static const {var.api}_fn {var.api}_fns[] = {{"]
    for e in var.exports:
        n = var.cname(e)
        lines.append(f"  {{\"{n}\", {n}_n_in, {n}_n_out, {n}_sparsity_in, {n}_sparsity_out, {n}_name_in, "
                     f"{n}_name_out, {n}_work, {{{n}_SZ_ARG, {n}_SZ_RES, {n}_SZ_IW, {n}_SZ_W}}, "
                     f"{len(e.inputs)}, {len(e.outputs)}, {n}_in_names, {n}_out_names, {n}_in_sizes, "
                     f"{n}_out_sizes}},")
    lines += ["};", ""]
    return lines


def _mismatch_decl(api_name: str) -> list[str]:
    """Declarations of ``<api>_mismatch`` and ``<api>_layout_find`` (the check without stdio).

    Parameters
    ----------
    api_name : str
        ``heli_api`` or ``heli_api_f32``.

    Returns
    -------
    list of str
        Header lines.
    """
    return ["/* The same check without formatting a message (no stdio: for targets). what: 0 none, 1 the number",
            " * of ports, 2 an input, 3 an output, 4 the work sizes; fn: index of the function in the check's",
            " * table, port: the port (2, 3). */",
            f"typedef struct {{ int what; int fn; int port; }} {api_name}_mismatch;",
            "/* Returns 0, or -1 with *m (m may be NULL) naming the first mismatch. */",
            f"int {api_name}_layout_find({api_name}_mismatch *m);", ""]


_CHECK_FN = r'''/* the first mismatch's place (heli_api_mismatch.what: 1 counts, 2 an input, 3 an output, 4 work) */
static int heli_api_port_ok(const char *want_name, const char *got_name, const casadi_int *sp, int want) {
  return sp && sp[0] == want && sp[1] == 1 && sp[2] == 1 && got_name && strcmp(got_name, want_name) == 0;
}

int heli_api_layout_find(heli_api_mismatch *m) {
  size_t k;
  int i;
  heli_api_mismatch none;
  if (!m) m = &none;
  m->what = 0;
  m->fn = -1;
  m->port = -1;
  for (k = 0; k < sizeof heli_api_fns / sizeof heli_api_fns[0]; ++k) {
    const heli_api_fn *f = &heli_api_fns[k];
    casadi_int sz[4];
    m->fn = (int)k;
    if (f->n_in() != f->nin || f->n_out() != f->nout) {
      m->what = 1;
      return -1;
    }
    for (i = 0; i < f->nin; ++i)
      if (!heli_api_port_ok(f->in_names[i], f->name_in(i), f->sp_in(i), f->in_sizes[i])) {
        m->what = 2;
        m->port = i;
        return -1;
      }
    for (i = 0; i < f->nout; ++i)
      if (!heli_api_port_ok(f->out_names[i], f->name_out(i), f->sp_out(i), f->out_sizes[i])) {
        m->what = 3;
        m->port = i;
        return -1;
      }
    if (f->work(&sz[0], &sz[1], &sz[2], &sz[3]) != 0 || sz[0] > f->sz[0] || sz[1] > f->sz[1] || sz[2] > f->sz[2] ||
        sz[3] > f->sz[3]) {
      m->what = 4;
      return -1;
    }
  }
  m->fn = -1;
  return 0;
}

int heli_api_layout_check(char *msg, size_t len) {
  heli_api_mismatch m;
  const heli_api_fn *f;
  const casadi_int *sp;
  const char *got, *want_name, *io;
  int want;
  if (heli_api_layout_find(&m) == 0) {
    if (msg && len) msg[0] = '\0';
    return 0;
  }
  if (!msg || !len) return -1;
  f = &heli_api_fns[m.fn];
  if (m.what == 1) {
    snprintf(msg, len, "layout mismatch: %s has %lld inputs and %lld outputs in the generated C, heli_api.h "
             "says %d and %d; make generate", f->name, (long long)f->n_in(), (long long)f->n_out(), f->nin, f->nout);
  } else if (m.what == 4) {
    snprintf(msg, len, "layout mismatch: %s needs work arrays larger than its header's SZ_* macros; make generate",
             f->name);
  } else {
    io = m.what == 2 ? "input" : "output";
    got = m.what == 2 ? f->name_in(m.port) : f->name_out(m.port);
    sp = m.what == 2 ? f->sp_in(m.port) : f->sp_out(m.port);
    want_name = m.what == 2 ? f->in_names[m.port] : f->out_names[m.port];
    want = m.what == 2 ? f->in_sizes[m.port] : f->out_sizes[m.port];
    snprintf(msg, len,
             "layout mismatch: %s %s %d is '%s' %lldx%lld%s in the generated C, heli_api.h says '%s' [%d]; "
             "rebuild the harness against one consistent generated/ (make generate)",
             f->name, io, m.port, got ? got : "?", sp ? (long long)sp[0] : -1LL, sp ? (long long)sp[1] : -1LL,
             (sp && sp[2] != 1) ? " sparse" : "", want_name, want);
  }
  return -1;
}
'''


def _csv_fill() -> list[str]:
    lines = ["void heli_csv_fill(double row[HELI_NCSV], double t, const double x[HELI_NX], "
             "const heli_reference_out *ref, const heli_ctrl_step_out *ctrl) {"]
    obj = {"x": "x", "r": "ref->r"}
    for i, (col, src, slot) in enumerate(signals.CSV):
        vec = signals.CSV_SOURCES[src]
        if vec is None:
            expr = src
        else:
            base = obj.get(src, f"ctrl->{src}")
            expr = f"{base}[HELI_{vec.key}_{slot.upper()}]"
        lines.append(f"  row[{i}] = {expr};  /* {col} */")
    lines += ["}", "", "void heli_csv_fill_state(double row[HELI_NCSV], double t, const double z[HELI_NZ]) {"]
    for i, (col, src, slot) in enumerate(signals.CSV):
        if src == "t":
            lines.append(f"  row[{i}] = t;  /* {col} */")
        elif src == "x" and slot in signals.Z.names:
            lines.append(f"  row[{i}] = z[HELI_Z_{slot.upper()}];  /* {col} */")
    lines += ["}", ""]
    return lines


def source(banner: str) -> str:
    """Text of ``heli_api.c``.

    Parameters
    ----------
    banner : str
        The "generated, do not edit" banner.

    Returns
    -------
    str
        Source text.
    """
    stems = sorted({e.file for e in EXPORTS})
    lines = [banner, '#include "heli_api.h"', "", "#include <math.h>", "#include <stdio.h>", "#include <string.h>", ""]
    lines += [f'#include "{s}.h"' for s in stems]
    lines += ["", "/* at least one element: C99 has no zero-length arrays */",
              "#define HELI_API_MAX1(n) ((n) > 0 ? (n) : 1)", "",
              "static int heli_api_nonfinite(const double *v, size_t n) {", "  size_t i;",
              "  for (i = 0; i < n; ++i)", "    if (!isfinite(v[i])) return 1;", "  return 0;", "}", ""]
    for e in EXPORTS:
        lines += _eval(e)
    lines += _check_table()
    lines.append(_CHECK_FN)
    for v in VECTORS:
        names = ", ".join(f'"{n}"' for n in v.names)
        lines.append(f"const char *const heli_names_{v.key}[HELI_N{v.key}] = {{{names}}};")
    lines.append("")
    lines += _csv_fill()
    return "\n".join(lines)


def header_f32(banner: str, var: Variant = FLOAT32) -> str:
    """Text of ``heli_api_f32.h``: the typed boundary of the single-precision period exports.

    Parameters
    ----------
    banner : str
        The "generated, do not edit" banner (naming the precision).
    var : Variant
        The variant (:data:`FLOAT32`).

    Returns
    -------
    str
        Header text: ``<name>_f32_in`` / ``_out`` structs of ``float`` fields, ``<name>_f32_eval``,
        ``<name>_f32_out_nonfinite`` and ``heli_api_f32_layout_check``; sizes from ``heli_layout.h``.
    """
    guard = f"{var.api.upper()}_H"
    lines = [banner, f"#ifndef {guard}", f"#define {guard}", "", "#include <stddef.h>", "",
             '#include "heli_layout.h"', "",
             f"/* Precision {var.precision}: every port is a {var.real}; the functions are the {var.precision}",
             " * variant of the exports of generated/heli_api.h with the same name plus the suffix",
             f" * {var.suffix} (codegen/float32.py: float constants, float libm, no promotion to double). */",
             f"#define {var.api.upper()}_PRECISION \"{var.precision}\"", ""]
    for e in var.exports:
        n = var.cname(e)
        lines += _struct(e, e.inputs, "in", var) + _struct(e, e.outputs, "out", var)
        lines.append(f"/* {n}: {e.doc} ({var.precision}). Returns 0 on success (CasADi's status otherwise). */")
        lines.append(f"int {n}_eval(const {n}_in *in, {n}_out *out);")
        lines.append("/* Index of the first output port holding a NaN or Inf, or -1 (SAFETY checks). */")
        lines.append(f"int {n}_out_nonfinite(const {n}_out *out);")
        lines.append("")
    lines += [
        "/* Check every port of every generated function of this precision against the structs above (see",
        " * heli_api_layout_check). Returns 0, or -1 with a message naming the function and the port. */",
        f"int {var.api}_layout_check(char *msg, size_t len);", "", *_mismatch_decl(var.api),
        f"#endif /* {guard} */"]
    return "\n".join(lines) + "\n"


def source_f32(banner: str, var: Variant = FLOAT32) -> str:
    """Text of ``heli_api_f32.c`` (see :func:`header_f32`).

    Parameters
    ----------
    banner : str
        The "generated, do not edit" banner.
    var : Variant
        The variant (:data:`FLOAT32`).

    Returns
    -------
    str
        Source text.
    """
    stems = sorted({var.stem(e) for e in var.exports})
    lines = [banner, f'#include "{var.api}.h"', "", "#include <math.h>", "#include <stdio.h>", "#include <string.h>",
             ""]
    lines += [f'#include "{s}.h"' for s in stems]
    lines += ["", f"/* the CasADi headers above must have been read with casadi_real = {var.real} (include them",
              f" * only through {var.api}.h, never in one file with generated/'s double headers) */",
              f"typedef char {var.api}_casadi_real_is_{var.real}[sizeof(casadi_real) == sizeof({var.real}) ? 1 : -1];",
              "", "/* at least one element: C99 has no zero-length arrays */",
              "#define HELI_API_MAX1(n) ((n) > 0 ? (n) : 1)", "",
              f"static int {var.api}_nonfinite(const {var.real} *v, size_t n) {{", "  size_t i;",
              "  for (i = 0; i < n; ++i)", "    if (!isfinite(v[i])) return 1;", "  return 0;", "}", ""]
    for e in var.exports:
        lines += _eval(e, var)
    lines += _check_table(var)
    lines.append(_CHECK_FN.replace("heli_api_fn", f"{var.api}_fn").replace("heli_api_port_ok", f"{var.api}_port_ok")
                 .replace("heli_api_layout_check", f"{var.api}_layout_check")
                 .replace("heli_api_layout_find", f"{var.api}_layout_find")
                 .replace("heli_api_mismatch", f"{var.api}_mismatch")
                 .replace("heli_api.h says", f"{var.api}.h says"))
    return "\n".join(lines)
