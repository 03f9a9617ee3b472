"""The ctypes loader (codegen/loader.py): argument checks, thread safety, many points per call.

* every kind of rejected argument (None, str, bytes, bool, complex, object,
  wrong shapes, NaN/inf) raises TypeError/ValueError naming the function and
  the argument, and ``allow_nonfinite=True`` still evaluates NaN/inf;
* one function object shared by several threads gives the serial results bit
  for bit (it did not when the object held the input/output buffers);
* an (n, size) call equals n single-point calls bit for bit, and a valid call
  equals the CasADi evaluator bit for bit.
"""

from __future__ import annotations

import re
from concurrent.futures import ThreadPoolExecutor
from decimal import Decimal

import numpy as np
import pytest
from heli_ptc.codegen.exports import EXPORTS, by_name

# helpers of the pointwise test (tests/ is on sys.path under pytest's default import mode)
from test_pointwise import eval_casadi, make_points

NAMES = [e.name for e in EXPORTS]
N = 300


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def assert_bit_equal(got, want, what=""):
    assert len(got) == len(want)
    for k, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g.shape == w.shape, (what, k, g.shape, w.shape)
        assert np.array_equal(bits(g), bits(w)), f"{what}: output {k} differs"


def pointwise(fn, inputs):
    """n single-point calls, stacked: one (n, size) array per output."""
    n = inputs[0].shape[0]
    rows = [fn(*[a[i] if a.shape[1] > 1 else float(a[i, 0]) for a in inputs]) for i in range(n)]
    return [np.array([r[k] for r in rows]).reshape(n, p.size) for k, p in enumerate(fn.export.outputs)]


@pytest.fixture(scope="module")
def points():
    return {name: make_points(name, N, seed=11) for name in NAMES}


def one_point(points, name, i=0):
    """Point i of export name as the natural single-point arguments (floats, 1-D arrays)."""
    return [a[i] if a.shape[1] > 1 else float(a[i, 0]) for a in points[name]]


# ------------------------------------------------------------------ valid calls


@pytest.mark.parametrize("name", NAMES)
def test_valid_calls_equal_casadi_bit_for_bit(name, clib, cfuncs, points):
    inputs = points[name]
    ref = eval_casadi(cfuncs[name], inputs)
    assert_bit_equal(pointwise(getattr(clib, name), inputs), ref, f"{name} point by point")
    assert_bit_equal(getattr(clib, name)(*inputs), ref, f"{name} vectorised")


@pytest.mark.parametrize("name", NAMES)
def test_vectorised_equals_pointwise(name, clib, points):
    fn = getattr(clib, name)
    inputs = points[name]
    want = pointwise(fn, inputs)
    got = fn(*inputs)
    assert [g.shape for g in got] == [(N, p.size) for p in fn.export.outputs]
    assert_bit_equal(got, want, name)
    # scalar ports as (n,) instead of (n, 1); vector ports Fortran-ordered, or a strided view
    flat = [a[:, 0] if a.shape[1] == 1 else np.asfortranarray(a) for a in inputs]
    assert_bit_equal(fn(*flat), want, f"{name} (n,) scalars, Fortran order")
    strided = [np.repeat(a, 2, axis=0)[::2] for a in inputs]
    assert not strided[0].flags.c_contiguous
    assert_bit_equal(fn(*strided), want, f"{name} strided views")


def test_vectorised_holds_single_point_arguments(clib, points):
    """pc and pp given once are used at every point."""
    fn = clib.heli_ctrl_step
    t, z, r, est, pc, pp = points["heli_ctrl_step"]
    got = fn(t[:, 0], z, r, est, pc[0], pp[0])
    want = pointwise(fn, [t, z, r, est, np.repeat(pc[:1], N, 0), np.repeat(pp[:1], N, 0)])
    assert_bit_equal(got, want)
    # one batched argument alone is enough (here the time)
    got = fn(t[:, 0], z[0], r[0], est[0], pc[0], pp[0])
    want = pointwise(fn, [t] + [np.repeat(a[:1], N, 0) for a in (z, r, est, pc, pp)])
    assert_bit_equal(got, want)


def test_vectorised_edge_sizes(clib, points):
    fn = clib.heli_reference
    t, refp = points["heli_reference"]
    (r0,) = fn(t[:0], refp[0])
    assert r0.shape == (0, 6)
    (r1,) = fn(t[:1], refp[:1])
    (p,) = fn(float(t[0, 0]), refp[0])
    assert r1.shape == (1, 6) and p.shape == (6,)
    assert np.array_equal(bits(r1[0]), bits(p))


def test_accepted_real_kinds_give_the_same_doubles(clib, points):
    fn = clib.heli_plant_rk4
    dt, z, v, pp = one_point(points, "heli_plant_rk4")
    (want,) = fn(dt, z, v, pp)
    for variant in ([np.float64(dt), z, v, pp],
                    [np.array(dt), z, v, pp],          # 0-d
                    [np.array([dt]), z, v, pp],        # size 1
                    [dt, list(z), tuple(v), pp]):
        (got,) = fn(*variant)
        assert np.array_equal(bits(got), bits(want))
    # integers are real numbers: converted to double exactly
    (a,) = fn(dt, z, np.array([3, -2]), pp)
    (b,) = fn(dt, z, np.array([3.0, -2.0]), pp)
    assert np.array_equal(bits(a), bits(b))
    (c,) = fn(dt, z, [np.int32(3), -2], pp)
    assert np.array_equal(bits(c), bits(b))
    (d,) = fn(dt, z, np.array([3, -2], dtype=np.float32), pp)
    assert np.array_equal(bits(d), bits(b))


def test_outputs_belong_to_the_call(clib, points):
    fn = clib.heli_ctrl_step
    first = fn(*one_point(points, "heli_ctrl_step", 0))
    keep = [o.copy() for o in first]
    second = fn(*one_point(points, "heli_ctrl_step", 1))
    assert_bit_equal(first, keep)  # the second call did not write into the first's outputs
    for o in first:
        assert o.dtype == np.float64 and o.flags.writeable
        o[...] = 0.0
    assert_bit_equal(fn(*one_point(points, "heli_ctrl_step", 1)), second)


def test_repr_names_the_ports(clib):
    assert repr(clib.heli_plant_rhs) == "<CFunction heli_plant_rhs(z[4], v[2], pp[14]) -> (z_dot[4])>"


# ------------------------------------------------------------------ rejected calls


BAD_TYPES = [
    (None, "NoneType"),
    ("1.0", "str"),
    (b"1", "bytes"),
    (True, "bool"),
    (np.bool_(False), "bool"),
    (1 + 0j, "complex"),
    (np.complex128(1.0), "complex"),
    (Decimal("1.5"), "Decimal"),
    (np.array([1.0], dtype=object), "object"),
    ({"t": 1.0}, "dict"),
]


@pytest.mark.parametrize(("bad", "what"), BAD_TYPES, ids=[w for _, w in BAD_TYPES])
def test_rejects_non_real_scalars(clib, points, bad, what):
    args = one_point(points, "heli_ctrl_step")
    args[0] = bad
    with pytest.raises(TypeError, match=rf"^heli_ctrl_step: argument 't' must be real numbers .*{what}"):
        clib.heli_ctrl_step(*args)


@pytest.mark.parametrize("bad", [
    [0.1, None, 0.2, 0.3],
    ["0.1", "0.2", "0.3", "0.4"],
    np.array([1, 0, 1, 0], dtype=bool),
    np.zeros(4, dtype=complex),
    np.array([Decimal(1)] * 4),
], ids=["list-with-None", "strings", "bool-array", "complex-array", "object-array"])
def test_rejects_non_real_arrays(clib, points, bad):
    args = one_point(points, "heli_ctrl_step")
    args[1] = bad
    with pytest.raises(TypeError, match=r"^heli_ctrl_step: argument 'z' must be real numbers"):
        clib.heli_ctrl_step(*args)
    # the same inside a batch
    batch = list(points["heli_ctrl_step"])
    batch[1] = np.array([bad] * 3)
    with pytest.raises(TypeError, match=r"^heli_ctrl_step: argument 'z' must be real numbers"):
        clib.heli_ctrl_step(*batch)


def test_rejects_ragged_lists(clib, points):
    args = one_point(points, "heli_ctrl_step")
    args[1] = [0.1, [0.2, 0.3], 0.4]
    with pytest.raises(ValueError, match=r"^heli_ctrl_step: argument 'z' is not an array of numbers"):
        clib.heli_ctrl_step(*args)


def test_shape_message(clib, points):
    args = one_point(points, "heli_ctrl_step")
    args[1] = np.zeros((2, 2))
    msg = "heli_ctrl_step: argument 'z' must have shape (4,) for one point or (n, 4) for n points, got (2, 2)"
    with pytest.raises(ValueError) as e:
        clib.heli_ctrl_step(*args)
    assert str(e.value) == msg


@pytest.mark.parametrize("shape", [(), (3,), (5,), (2, 2), (4, 1), (1, 4, 1), (4, 3), (3, 4, 1), (0,)])
def test_rejects_vector_shapes(clib, points, shape):
    args = one_point(points, "heli_ctrl_step")
    args[1] = np.full(shape, 0.1)
    with pytest.raises(ValueError, match=r"^heli_ctrl_step: argument 'z' must have shape \(4,\).*got "
                       + re.escape(str(shape)) + "$"):
        clib.heli_ctrl_step(*args)


def test_rejects_a_transposed_batch(clib, points):
    t, z, r, est, pc, pp = points["heli_ctrl_step"]
    with pytest.raises(ValueError, match=r"argument 'z' must have shape \(4,\) .* got \(4, 300\)"):
        clib.heli_ctrl_step(t, z.T, r, est, pc, pp)


@pytest.mark.parametrize("shape", [(2, 2), (3, 2), (1, 1, 1)])
def test_rejects_scalar_shapes(clib, points, shape):
    args = one_point(points, "heli_ctrl_step")
    args[0] = np.full(shape, 0.5)
    with pytest.raises(ValueError, match=r"^heli_ctrl_step: argument 't' must be a scalar"):
        clib.heli_ctrl_step(*args)


def test_rejects_mismatched_point_counts(clib, points):
    t, z, r, est, pc, pp = points["heli_ctrl_step"]
    with pytest.raises(ValueError, match=r"^heli_ctrl_step: argument 'z' has 299 points but argument 't' has 300"):
        clib.heli_ctrl_step(t, z[:-1], r, est, pc, pp)


def test_rejects_wrong_argument_counts(clib, points):
    args = one_point(points, "heli_ctrl_step")
    with pytest.raises(TypeError, match=r"^heli_ctrl_step: expected 6 arguments \(t, z, r, est, pc, pp\), got 5"):
        clib.heli_ctrl_step(*args[:5])
    with pytest.raises(TypeError, match=r"got 7"):
        clib.heli_ctrl_step(*args, 1.0)


@pytest.mark.parametrize("name", NAMES)
def test_every_input_must_be_finite(name, clib, points):
    """NaN, inf and -inf in any slot of any port: ValueError naming the port; allow_nonfinite evaluates."""
    fn = getattr(clib, name)
    for j, port in enumerate(fn.export.inputs):
        for bad in (np.nan, np.inf, -np.inf):
            args = one_point(points, name)
            slot = port.size - 1
            if port.size == 1:
                args[j] = bad
                where = ""
            else:
                args[j] = args[j].copy()
                args[j][slot] = bad
                where = f" at index {slot}"
            with pytest.raises(ValueError, match=rf"^{name}: argument '{port.name}' must be finite, "
                                                 rf"got -?(nan|inf){where} \(allow_nonfinite"):
                fn(*args)
            out = fn(*args, allow_nonfinite=True)
            assert [o.shape for o in out] == [(p.size,) for p in fn.export.outputs]
            # the same inside a batch: the error gives the point and the slot
            batch = [a.copy() for a in points[name]]
            batch[j][7, slot] = bad
            idx = f"\\(7, {slot}\\)"
            with pytest.raises(ValueError, match=rf"^{name}: argument '{port.name}' must be finite, .* at index {idx}"):
                fn(*batch)
            many = fn(*batch, allow_nonfinite=True)
            single = fn(*[a[7] for a in batch], allow_nonfinite=True)
            assert_bit_equal([m[7] for m in many], single, f"{name}.{port.name}={bad}")


def test_nan_propagates_with_allow_nonfinite(clib, points):
    args = one_point(points, "heli_plant_rhs")
    args[0] = args[0].copy()
    args[0][1] = np.nan  # a velocity
    (zd,) = clib.heli_plant_rhs(*args, allow_nonfinite=True)
    assert np.isnan(zd[0])


def test_longdouble_beyond_double_range_is_non_finite(clib, points):
    args = one_point(points, "heli_reference")
    args[0] = np.longdouble("1e400") if np.finfo(np.longdouble).max > 1e400 else np.inf
    with pytest.raises(ValueError, match=r"^heli_reference: argument 't' must be finite, got inf"), \
            np.errstate(over="ignore"):
        clib.heli_reference(*args)


# ------------------------------------------------------------------ threads


@pytest.mark.parametrize("name", ["heli_ctrl_step", "heli_sampled_step"])
def test_one_function_object_from_many_threads(name, clib):
    """Point calls and small batches of one shared object from 8 threads == a serial run, bit for bit."""
    fn = getattr(clib, name)
    n = 4000
    inputs = make_points(name, n, seed=5)
    serial = [fn(*[a[i] for a in inputs]) for i in range(n)]

    def point(i):
        return fn(*[a[i] for a in inputs])

    with ThreadPoolExecutor(max_workers=8) as ex:
        threaded = list(ex.map(point, range(n)))
    for i, (s, t) in enumerate(zip(serial, threaded, strict=True)):
        assert_bit_equal(t, s, f"{name} point {i}")

    chunks = [slice(k, k + 50) for k in range(0, n, 50)]
    with ThreadPoolExecutor(max_workers=8) as ex:
        parts = list(ex.map(lambda c: fn(*[a[c] for a in inputs]), chunks))
    whole = [np.concatenate([p[k] for p in parts]) for k in range(len(fn.export.outputs))]
    assert_bit_equal(whole, [np.array([s[k] for s in serial]) for k in range(len(whole))], f"{name} batches")


def test_export_lookup_matches(clib):
    for name in NAMES:
        assert clib.functions[name].export == by_name(name)
        assert getattr(clib, name) is clib.functions[name]
    with pytest.raises(AttributeError):
        _ = clib.heli_no_such_function


def test_build_shared_names_the_failing_source_and_the_compiler_output(tmp_path) -> None:
    """A generated directory with one broken source: BuildError with its compile command and the compiler's message;
    the good source beside it still compiles, and nothing is cached."""
    from heli_ptc.codegen.loader import CACHE, BuildError, build_shared
    (tmp_path / "good.c").write_text("double heli_good(double x) { return 2.0 * x; }\n")
    (tmp_path / "broken.c").write_text("double heli_broken(double x) { return x +; }\n")
    before = set(CACHE.glob("*.so")) if CACHE.exists() else set()
    with pytest.raises(BuildError, match=r"(?s)compiling generated C failed:.*-c \S*broken\.c.*error"):
        build_shared(tmp_path)
    assert set(CACHE.glob("*.so")) == before
    (tmp_path / "broken.c").unlink()
    import ctypes
    lib = ctypes.CDLL(str(build_shared(tmp_path)))
    lib.heli_good.restype = ctypes.c_double
    assert lib.heli_good(ctypes.c_double(1.5)) == 3.0


def test_build_shared_recompiles_only_sources_whose_text_or_headers_changed(tmp_path) -> None:
    """The per-source object cache: an edit of one source, or of a header (directly or through another header),
    gives new objects for exactly the sources it reaches; the library computes the edited functions."""
    import ctypes

    from heli_ptc.codegen.loader import EQUIVALENCE_FLAGS, _object_paths, build_shared

    (tmp_path / "k.h").write_text("#define HELI_K 2.0\n")
    (tmp_path / "via.h").write_text('#include "k.h"\n')
    (tmp_path / "a.c").write_text('#include "via.h"\ndouble heli_a(double x) { return HELI_K * x; }\n')
    (tmp_path / "b.c").write_text("double heli_b(double x) { return x + 1.0; }\n")
    (tmp_path / "c.c").write_text("double heli_c(double x) { return x - 1.0; }\n")
    sources = sorted(tmp_path.glob("*.c"))
    cmd = ["cc", *(f for f in EQUIVALENCE_FLAGS if f != "-shared")]

    def objects() -> dict[str, object]:
        return {p.name: o for p, o in zip(sources, _object_paths(tmp_path, sources, [cmd] * len(sources)), strict=True)}

    def call(lib: ctypes.CDLL, name: str, x: float) -> float:
        f = getattr(lib, name)
        f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
        return f(x)

    first = objects()
    build_shared(tmp_path, cc="cc")
    assert all(o.exists() for o in first.values())
    (tmp_path / "b.c").write_text("double heli_b(double x) { return x + 2.0; }\n")
    after_b = objects()
    assert [n for n in first if first[n] != after_b[n]] == ["b.c"]
    (tmp_path / "k.h").write_text("#define HELI_K 3.0\n")  # reaches a.c through via.h
    after_k = objects()
    assert [n for n in first if after_b[n] != after_k[n]] == ["a.c"]
    lib = ctypes.CDLL(str(build_shared(tmp_path, cc="cc")))
    assert (call(lib, "heli_a", 1.0), call(lib, "heli_b", 1.0), call(lib, "heli_c", 1.0)) == (3.0, 3.0, 0.0)
