"""A jaxpr as one C function, built with the system's C compiler and called through ctypes.

The C backend of ``Simulator.stepper`` (``backend="c"``). It translates the *traced* one-step program,
the same jaxpr that XLA compiles (derived from the Lagrangian by AD), primitive by primitive. No
physics is written here, so there is still one definition of the dynamics. A batch-1 step of a 7-DOF arm
is ~10 000 primitives on one-element arrays. XLA:CPU runs them as a few hundred separate kernels, and
the C compiler makes them one straight-line function (docs/simulator.md, "Latency").

Supported: the elementwise primitives, the layout primitives (their element maps are computed here with
NumPy, on index arrays), reductions, ``dot_general``, and the call primitives (``jit``, ``custom_jvp_call``,
``custom_vjp_call``, ``scan``, ``while``, ``cond``), inlined. Anything else raises ``NotImplementedError``
naming the primitive and the JAX versions covered (``SUPPORTED_JAX``). Values follow IEEE semantics (no ``-ffast-math``), so the non-finite checks of the
step hold. ``max``/``min`` propagate NaN as XLA's do.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import stat
import subprocess
import tempfile

import numpy as np

_C_TYPES = {
    np.dtype(np.float32): "float", np.dtype(np.float64): "double", np.dtype(np.bool_): "unsigned char",
    np.dtype(np.int8): "int8_t", np.dtype(np.int16): "int16_t", np.dtype(np.int32): "int32_t",
    np.dtype(np.int64): "int64_t", np.dtype(np.uint8): "uint8_t", np.dtype(np.uint16): "uint16_t",
    np.dtype(np.uint32): "uint32_t", np.dtype(np.uint64): "uint64_t",
}

_PRELUDE = """\
#include <math.h>
#include <stdint.h>
#include <string.h>
static inline float jx_maxf(float a, float b) { return (a != a || b != b) ? a + b : (a > b ? a : b); }
static inline float jx_minf(float a, float b) { return (a != a || b != b) ? a + b : (a < b ? a : b); }
static inline double jx_max(double a, double b) { return (a != a || b != b) ? a + b : (a > b ? a : b); }
static inline double jx_min(double a, double b) { return (a != a || b != b) ? a + b : (a < b ? a : b); }
"""

# Float primitives mapped to libm (the float32 name is this with an "f" suffix).
_LIBM = {"sin": "sin", "cos": "cos", "tan": "tan", "asin": "asin", "acos": "acos", "atan": "atan",
         "sinh": "sinh", "cosh": "cosh", "tanh": "tanh", "asinh": "asinh", "acosh": "acosh",
         "atanh": "atanh", "exp": "exp", "exp2": "exp2", "log": "log", "log1p": "log1p", "expm1": "expm1",
         "sqrt": "sqrt", "cbrt": "cbrt", "floor": "floor", "ceil": "ceil", "abs": "fabs", "erf": "erf"}
_LIBM2 = {"atan2": "atan2", "pow": "pow", "rem": "fmod", "nextafter": "nextafter"}
_INFIX = {"add": "+", "add_any": "+", "sub": "-", "mul": "*", "div": "/", "eq": "==", "ne": "!=", "lt": "<",
          "le": "<=", "gt": ">", "ge": ">="}
# {a}: the operand; {f}: "f" for float32 (libm's float names)
_UNARY_TEMPLATES = {"is_finite": "(isfinite({a}) != 0)", "sign": "(({a}) > 0 ? 1 : (({a}) < 0 ? -1 : ({a})))",
                    "rsqrt": "(1 / sqrt{f}({a}))", "logistic": "(1 / (1 + exp{f}(-({a}))))", "square": "({a} * {a})"}
_LOGICAL = {"and": ("&&", "&"), "or": ("||", "|"), "xor": ("!=", "^")}
_IDENTITY = {"copy", "copy_p", "reduce_precision", "optimization_barrier", "stop_gradient"}
_CALLS = {"jit": "jaxpr", "pjit": "jaxpr", "closed_call": "call_jaxpr", "core_call": "call_jaxpr",
          "custom_jvp_call": "call_jaxpr", "custom_vjp_call": "call_jaxpr", "custom_vjp_call_jaxpr": "fun_jaxpr",
          "remat": "jaxpr", "remat2": "jaxpr", "checkpoint": "jaxpr", "custom_lin": None}
_REDUCTIONS = {"reduce_sum": ("+", "0"), "reduce_prod": ("*", "1"), "reduce_max": ("max", "-INFINITY"),
               "reduce_min": ("min", "INFINITY"), "reduce_and": ("&&", "1"), "reduce_or": ("||", "0")}
_CUMULATIVE = {"cumsum": "+", "cumprod": "*", "cummax": "max", "cummin": "min"}
_STACK_LIMIT = 1 << 20  # bytes of local arrays: a thread's stack is 8 MiB by default on Linux
# The JAX versions whose primitives (names and parameters) this translator covers; pyproject.toml
# declares the same range as [tool.jaxarm] c-backend-jax (tests/test_c_backend_boundary.py ties them).
# A JAX outside it may rename or add primitives: translation then stops at the first one it does not know.
SUPPORTED_JAX = (">=0.4.30", "<0.11")


def _version_tuple(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", text.split("+")[0])[:3])


def jax_in_supported_range(version: str) -> bool:
    """Whether JAX ``version`` (e.g. ``"0.10.2"``) lies in ``SUPPORTED_JAX``."""
    low, high = (_version_tuple(bound.lstrip("<>=")) for bound in SUPPORTED_JAX)
    return low <= _version_tuple(version) < high


def _unknown_primitive(name: str) -> NotImplementedError:
    """The error for a primitive the translator does not know: its name, the supported JAX range, the running JAX."""
    import jax

    where = "inside" if jax_in_supported_range(jax.__version__) else "OUTSIDE"
    return NotImplementedError(
        f"the C backend does not translate primitive {name!r}; the translator covers the primitives of JAX "
        f"{','.join(SUPPORTED_JAX)} (pyproject.toml [tool.jaxarm] c-backend-jax) and this is JAX "
        f"{jax.__version__}, {where} that range; use backend='xla' for this program")


class _Value:
    """A value of the C program: an array ``base`` (a C expression of a pointer) or a scalar literal."""

    def __init__(self, shape, dtype, base=None, literal=None):
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)
        self.base, self.literal = base, literal
        self.size = int(np.prod(self.shape, dtype=int))

    def at(self, index) -> str:
        if self.literal is not None:
            return self.literal
        return f"{self.base}[{index}]"


def _c_type(dtype) -> str:
    try:
        return _C_TYPES[np.dtype(dtype)]
    except KeyError:
        raise NotImplementedError(f"the C backend has no C type for dtype {np.dtype(dtype)}") from None


def _c_literal(value, dtype) -> str:
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return "1" if bool(value) else "0"
    if dtype.kind in "iu":
        return f"(({_c_type(dtype)}){int(value)}LL)" if dtype.kind == "i" else f"(({_c_type(dtype)}){int(value)}ULL)"
    value = float(value)
    if np.isnan(value):
        text = "NAN"
    elif np.isinf(value):
        text = "INFINITY" if value > 0 else "(-INFINITY)"
    else:
        text = value.hex()  # exact
    return f"(({_c_type(dtype)}){text})"


class _Emitter:
    def __init__(self):
        self.lines: list[str] = []
        self.statics: list[str] = []
        self.counter = 0
        self.stack_bytes = 0
        self.depth = 1

    def name(self, prefix="v") -> str:
        self.counter += 1
        return f"{prefix}{self.counter}"

    def emit(self, line: str) -> None:
        self.lines.append("  " * self.depth + line)

    def array(self, shape, dtype) -> _Value:
        value = _Value(shape, dtype, base=self.name())
        self.stack_bytes += max(value.size, 1) * np.dtype(dtype).itemsize
        self.emit(f"{_c_type(dtype)} {value.base}[{max(value.size, 1)}];")
        return value

    def constant(self, array) -> _Value:
        array = np.asarray(array)
        if array.size == 1:
            return _Value(array.shape, array.dtype, literal=_c_literal(array.reshape(-1)[0], array.dtype))
        name = self.name("k")
        items = ", ".join(_c_literal(x, array.dtype) for x in array.reshape(-1))
        self.statics.append(f"static const {_c_type(array.dtype)} {name}[{array.size}] = {{{items}}};")
        return _Value(array.shape, array.dtype, base=name)

    def table(self, indices) -> str:
        name = self.name("t")
        items = ", ".join(str(int(i)) for i in np.ravel(indices))
        self.statics.append(f"static const int32_t {name}[{max(np.size(indices), 1)}] = {{{items}}};")
        return name

    # ---- loops ------------------------------------------------------------------------------------------
    def assign(self, out: _Value, expression, sources) -> None:
        """out[i] = expression(*[source at its index for i]) for every element of out; each source's index
        map is ``"i"`` (same layout), ``"0"`` (one element) or an index array."""
        if out.size == 0:
            return
        maps = []
        for source in sources:
            if isinstance(source, tuple):  # (value, index array)
                maps.append(source)
            elif source.size == out.size and source.shape == out.shape:
                maps.append((source, "i"))
            elif source.size == 1:
                maps.append((source, "0"))
            else:
                shape = np.broadcast_shapes(source.shape, out.shape)
                if shape != out.shape:
                    raise NotImplementedError(f"the C backend cannot broadcast {source.shape} to {out.shape}")
                index = np.broadcast_to(np.arange(source.size).reshape(source.shape), out.shape)
                maps.append((source, index))
        if out.size == 1:
            terms = [value.at(0 if isinstance(m, str) else int(np.ravel(m)[0])) for value, m in maps]
            self.emit(f"{out.base}[0] = {expression(*terms)};")
            return
        terms = []
        for value, m in maps:
            if isinstance(m, str):
                terms.append(value.at(m))
            else:
                m = np.ravel(m)
                if np.array_equal(m, np.arange(out.size) + m[0]):
                    terms.append(value.at(f"i + {int(m[0])}"))
                elif np.all(m == m[0]):
                    terms.append(value.at(int(m[0])))
                else:
                    terms.append(value.at(f"{self.table(m)}[i]"))
        self.emit(f"for (int i = 0; i < {out.size}; ++i) {out.base}[i] = {expression(*terms)};")

    def copy(self, out: _Value, source: _Value) -> None:
        self.assign(out, lambda a: a, [source])


def _combiner(op, dtype):
    """The C expression of ``a op b`` (``op``: an infix operator, ``"max"`` or ``"min"``, NaN-propagating on
    floats as XLA's) for ``dtype``."""
    if op not in ("max", "min"):
        return lambda a, b: f"({a} {op} {b})"
    if np.dtype(dtype).kind == "f":
        suffix = "f" if np.dtype(dtype) == np.float32 else ""
        return lambda a, b: f"jx_{op}{suffix}({a}, {b})"
    compare = ">" if op == "max" else "<"
    return lambda a, b: f"(({a}) {compare} ({b}) ? ({a}) : ({b}))"


def _literal_or_var(env, atom) -> _Value:
    if not hasattr(atom, "val"):
        return env[atom]
    value = np.asarray(atom.val, dtype=atom.aval.dtype)  # a Literal
    if value.size != 1:
        raise NotImplementedError("the C backend takes scalar literals only")
    return _Value(value.shape, value.dtype, literal=_c_literal(value.reshape(-1)[0], value.dtype))


class _Translator:
    def __init__(self):
        self.out = _Emitter()

    def closed(self, closed_jaxpr, inputs):
        consts = [self.out.constant(c) for c in closed_jaxpr.consts]
        return self.jaxpr(closed_jaxpr.jaxpr, consts + list(inputs))

    def jaxpr(self, jaxpr, inputs):
        env = {}
        if len(jaxpr.constvars) + len(jaxpr.invars) != len(inputs):
            raise NotImplementedError("the C backend got a jaxpr with unbound constants")
        for var, value in zip(list(jaxpr.constvars) + list(jaxpr.invars), inputs):
            env[var] = value
        for eqn in jaxpr.eqns:
            args = [_literal_or_var(env, a) for a in eqn.invars]
            results = self.equation(eqn, args)
            for var, value in zip(eqn.outvars, results):
                env[var] = value
        return [_literal_or_var(env, a) for a in jaxpr.outvars]

    # ---- one equation -----------------------------------------------------------------------------------
    def equation(self, eqn, args):
        name, params = eqn.primitive.name, eqn.params
        avals = [v.aval for v in eqn.outvars]
        out = self.out
        if name in _CALLS:
            key = _CALLS[name]
            inner = params.get(key) if key else None
            if inner is None:
                raise _unknown_primitive(name)
            if hasattr(inner, "consts"):
                return self.closed(inner, args)
            return self.jaxpr(inner, args)
        if name in _IDENTITY:
            return list(args)
        if name == "scan":
            return self.scan(params, args)
        if name == "while":
            return self.while_loop(params, args)
        if name == "cond":
            return self.cond(params, args)
        if len(avals) != 1:
            if name == "unstack":
                return self.layout_many(name, params, args, avals)
            raise _unknown_primitive(name)
        aval = avals[0]
        if name in ("reshape", "squeeze", "expand_dims") or (
                name == "broadcast_in_dim" and args[0].size == int(np.prod(aval.shape, dtype=int))):
            source = args[0]
            return [_Value(aval.shape, aval.dtype, base=source.base, literal=source.literal)]
        if name == "convert_element_type" and np.dtype(aval.dtype) == args[0].dtype:
            return [args[0]]
        if name == "iota":
            shape, dimension = tuple(params["shape"]), int(params["dimension"])
            ramp = np.arange(shape[dimension]).reshape([-1 if d == dimension else 1 for d in range(len(shape))])
            return [out.constant(np.broadcast_to(ramp, shape).astype(aval.dtype))]
        if name in ("slice", "concatenate", "stack", "broadcast_in_dim", "transpose", "rev", "pad"):
            return [self.layout(name, params, args, aval)]
        if name in _REDUCTIONS:
            return [self.reduction(name, params, args[0], aval)]
        if name in _CUMULATIVE:
            return [self.cumulative(name, params, args[0], aval)]
        if name == "dot_general":
            return [self.dot_general(params, args, aval)]
        result = out.array(aval.shape, aval.dtype)
        out.assign(result, *self.elementwise(name, params, args, aval))
        return [result]

    def elementwise(self, name, params, args, aval):
        dtype = np.dtype(aval.dtype)
        floating = args[0].dtype.kind == "f"
        suffix = "f" if args[0].dtype == np.float32 else ""
        if name in _INFIX:
            op = _INFIX[name]
            return (lambda a, b: f"({a} {op} {b})"), args
        if name in _LOGICAL:
            logical, bitwise = _LOGICAL[name]
            op = logical if args[0].dtype == np.bool_ else bitwise
            return (lambda a, b: f"({a} {op} {b})"), args
        if name == "not":
            op = "!" if args[0].dtype == np.bool_ else "~"
            return (lambda a: f"({op}{a})"), args
        if name == "neg":
            return (lambda a: f"(-{a})"), args
        if name in ("max", "min"):
            return _combiner(name, args[0].dtype), args
        if name == "select_n":
            def select(predicate, *cases):
                if len(cases) == 2:
                    return f"({predicate} ? {cases[1]} : {cases[0]})"
                text = cases[-1]
                for k in range(len(cases) - 2, -1, -1):
                    text = f"({predicate} == {k} ? {cases[k]} : {text})"
                return text
            return select, args
        if name == "clamp":  # clamp(lo, x, hi) = min(max(x, lo), hi)
            at_least, at_most = _combiner("max", args[1].dtype), _combiner("min", args[1].dtype)
            return (lambda lo, v, hi: at_most(at_least(v, lo), hi)), args
        if name == "convert_element_type":
            c_type = _c_type(dtype)
            if dtype == np.bool_:
                return (lambda a: f"(({a}) != 0)"), args
            if floating and dtype.kind in "iu":  # as XLA: NaN -> 0, saturated at the integer range (C: undefined)
                info = np.iinfo(dtype)
                low, high = _c_literal(info.min, dtype), _c_literal(info.max, dtype)
                return (lambda a: f"(({a}) != ({a}) ? 0 : (({a}) <= {low} ? {low} : (({a}) >= {high} ? {high} : "
                                  f"({c_type})({a}))))"), args
            return (lambda a: f"(({c_type})({a}))"), args
        if not floating and name not in ("abs", "sign", "integer_pow", "square", "rem"):
            raise NotImplementedError(f"the C backend translates {name!r} for floats only")
        if name in _LIBM:
            if name == "abs" and not floating:
                return (lambda a: f"(({a}) < 0 ? -({a}) : ({a}))"), args
            function = _LIBM[name] + suffix
            return (lambda a: f"{function}({a})"), args
        if name in _LIBM2:
            if name == "rem" and not floating:
                return (lambda a, b: f"({a} % {b})"), args
            function = _LIBM2[name] + suffix
            return (lambda a, b: f"{function}({a}, {b})"), args
        if name == "round":
            function = ("rint" if int(params["rounding_method"]) == 1 else "round") + suffix
            return (lambda a: f"{function}({a})"), args
        if name in _UNARY_TEMPLATES:
            template = _UNARY_TEMPLATES[name]
            return (lambda a: template.format(a=a, f=suffix)), args
        if name == "integer_pow":
            y = int(params["y"])
            def power(a):
                product = " * ".join([a] * abs(y)) if y else "1"
                return f"({product})" if y >= 0 else f"(1 / ({product}))"
            return power, args
        raise _unknown_primitive(name)

    # ---- layout: element maps computed on index arrays -------------------------------------------------------
    def layout(self, name, params, args, aval):
        result = self.out.array(aval.shape, aval.dtype)
        ids = [np.arange(a.size).reshape(a.shape) + 1j * k for k, a in enumerate(args)]
        mapped = _numpy_layout(name, params, ids, aval)
        for k, source in enumerate(args):
            mask = np.ravel(np.imag(mapped) == k)
            if not mask.any():
                continue
            destination = np.flatnonzero(mask)
            origin = np.ravel(np.real(mapped)).astype(int)[mask]
            self._scatter(result, destination, source, origin)
        return result

    def layout_many(self, name, params, args, avals):
        source = args[0]
        ids = np.arange(source.size).reshape(source.shape)
        results = []
        for k, aval in enumerate(avals):
            part = np.take(ids, k, axis=params["axis"])
            results.append(self.out.array(aval.shape, aval.dtype))
            self._scatter(results[-1], np.arange(part.size), source, np.ravel(part))
        return results

    def _scatter(self, result, destination, source, origin):
        if source.literal is not None:
            origin = np.zeros_like(origin)
        contiguous_destination = np.array_equal(destination, np.arange(len(destination)) + destination[0])
        if contiguous_destination:
            start = int(destination[0])
            target = _Value((len(destination),), result.dtype, base=f"({result.base} + {start})" if start else result.base)
            self.out.assign(target, lambda a: a, [(source, origin)])
            return
        if np.array_equal(origin, np.arange(len(origin)) + origin[0]) and source.literal is None:
            start = int(origin[0])
            self.out.emit(f"for (int i = 0; i < {len(destination)}; ++i) "
                          f"{result.base}[{self.out.table(destination)}[i]] = {source.base}[i + {start}];")
            return
        for d, o in zip(destination, origin):
            self.out.emit(f"{result.base}[{int(d)}] = {source.at(int(o))};")

    def reduction(self, name, params, source, aval):
        op, identity = _REDUCTIONS[name]
        result = self.out.array(aval.shape, aval.dtype)
        axes = tuple(params["axes"])
        if not axes:
            self.out.copy(result, source)
            return result
        combine = _combiner(op, source.dtype)
        if op in ("max", "min") and source.dtype.kind != "f":  # the identity of an integer max/min
            info = np.iinfo(source.dtype)
            identity = _c_literal(info.min if op == "max" else info.max, source.dtype)
        self.out.assign(result, lambda: identity, [])
        kept = [d for d in range(len(source.shape)) if d not in axes]
        index = np.arange(source.size).reshape(source.shape)
        moved = np.transpose(index, kept + list(axes)).reshape(result.size, -1)
        for column in moved.T:
            self.out.assign(result, combine, [result, (source, column)])
        return result

    def cumulative(self, name, params, source, aval):
        combine = _combiner(_CUMULATIVE[name], source.dtype)
        result = self.out.array(aval.shape, aval.dtype)
        axis = int(params["axis"])
        index = np.moveaxis(np.arange(source.size).reshape(source.shape), axis, 0)
        if params.get("reverse"):
            index = index[::-1]
        index = index.reshape(index.shape[0], -1)  # (along the axis, the other elements), in scan order
        for k in range(index.shape[0]):
            for here, before in zip(index[k], index[k - 1] if k else index[k]):
                term = source.at(int(here))
                if k:
                    term = combine(f"{result.base}[{int(before)}]", term)
                self.out.emit(f"{result.base}[{int(here)}] = {term};")
        return result

    def dot_general(self, params, args, aval):
        (lhs_contract, rhs_contract), (lhs_batch, rhs_batch) = params["dimension_numbers"]
        lhs, rhs = args
        result = self.out.array(aval.shape, aval.dtype)
        li = np.arange(lhs.size).reshape(lhs.shape)
        ri = np.arange(rhs.size).reshape(rhs.shape)
        lhs_free = [d for d in range(len(lhs.shape)) if d not in lhs_contract and d not in lhs_batch]
        rhs_free = [d for d in range(len(rhs.shape)) if d not in rhs_contract and d not in rhs_batch]
        l_perm = np.transpose(li, list(lhs_batch) + lhs_free + list(lhs_contract))
        r_perm = np.transpose(ri, list(rhs_batch) + rhs_free + list(rhs_contract))
        nb = int(np.prod([lhs.shape[d] for d in lhs_batch], dtype=int))
        nl = int(np.prod([lhs.shape[d] for d in lhs_free], dtype=int))
        nr = int(np.prod([rhs.shape[d] for d in rhs_free], dtype=int))
        nk = int(np.prod([lhs.shape[d] for d in lhs_contract], dtype=int))
        l_perm = l_perm.reshape(nb, nl, 1, nk)
        r_perm = r_perm.reshape(nb, 1, nr, nk)
        lk = np.broadcast_to(l_perm, (nb, nl, nr, nk)).reshape(-1, nk)
        rk = np.broadcast_to(r_perm, (nb, nl, nr, nk)).reshape(-1, nk)
        zero = _c_literal(0, aval.dtype)
        self.out.assign(result, lambda: zero, [])
        for k in range(nk):
            self.out.assign(result, lambda acc, a, b: f"({acc} + {a} * {b})", [result, (lhs, lk[:, k]), (rhs, rk[:, k])])
        return result

    # ---- control flow --------------------------------------------------------------------------------
    def _end(self):
        self.out.depth -= 1
        self.out.emit("}")

    def _carries(self, init):
        """Mutable copies of a loop's initial values."""
        carries = []
        for value in init:
            carries.append(self.out.array(value.shape, value.dtype))
            self.out.copy(carries[-1], value)
        return carries

    def _commit(self, targets, values):
        """targets[k] <- values[k] for all k, through temporaries (a value may alias another target)."""
        temporaries = []
        for target, value in zip(targets, values):
            temporary = self.out.array(target.shape, target.dtype)
            self.out.copy(temporary, value)
            temporaries.append(temporary)
        for target, temporary in zip(targets, temporaries):
            self.out.copy(target, temporary)

    def scan(self, params, args):
        body = params["jaxpr"]
        length, n_consts, n_carry = int(params["length"]), int(params["num_consts"]), int(params["num_carry"])
        consts, init, xs = args[:n_consts], args[n_consts:n_consts + n_carry], args[n_consts + n_carry:]
        carries = self._carries(init)
        y_avals = [v.aval for v in body.jaxpr.outvars[n_carry:]]
        ys = [self.out.array((length,) + tuple(a.shape), a.dtype) for a in y_avals]
        index = self.out.name("s")
        step = f"({length - 1} - {index})" if params["reverse"] else index
        self.out.emit(f"for (int {index} = 0; {index} < {length}; ++{index}) {{")
        self.out.depth += 1
        x_slices = []
        for x in xs:
            if x.literal is not None:  # a one-element constant: its one slice is itself
                x_slices.append(_Value(x.shape[1:], x.dtype, literal=x.literal))
                continue
            size = x.size // length
            x_slices.append(_Value(x.shape[1:], x.dtype, base=f"({x.base} + {step} * {size})"))
        outputs = self.closed(body, list(consts) + carries + x_slices)
        self._commit(carries, outputs[:n_carry])
        for y, value in zip(ys, outputs[n_carry:]):
            size = y.size // length
            self.out.copy(_Value(y.shape[1:], y.dtype, base=f"({y.base} + {step} * {size})"), value)
        self._end()
        return carries + ys

    def while_loop(self, params, args):
        n_cond, n_body = int(params["cond_nconsts"]), int(params["body_nconsts"])
        cond_consts, body_consts, init = args[:n_cond], args[n_cond:n_cond + n_body], args[n_cond + n_body:]
        carries = self._carries(init)
        self.out.emit("for (;;) {")
        self.out.depth += 1
        (predicate,) = self.closed(params["cond_jaxpr"], list(cond_consts) + carries)
        self.out.emit(f"if (!{predicate.at(0)}) break;")
        outputs = self.closed(params["body_jaxpr"], list(body_consts) + carries)
        self._commit(carries, outputs)
        self._end()
        return carries

    def cond(self, params, args):
        branches = params["branches"]
        index, operands = args[0], args[1:]
        avals = [v.aval for v in branches[0].jaxpr.outvars]
        results = [self.out.array(a.shape, a.dtype) for a in avals]
        for k, branch in enumerate(branches):
            keyword = "if" if k == 0 else "else if"
            test = f"{index.at(0)} == {k}" if k < len(branches) - 1 else "1"
            self.out.emit(f"{keyword} ({test}) {{")
            self.out.depth += 1
            outputs = self.closed(branch, list(operands))
            for result, value in zip(results, outputs):
                self.out.copy(result, value)
            self._end()
        return results


def _numpy_layout(name, params, ids, aval):
    """The primitive applied to arrays of element ids (real: flat index, imaginary: operand number)."""
    if name == "slice":
        strides = params.get("strides") or (1,) * len(params["start_indices"])
        return ids[0][tuple(slice(s, e, st) for s, e, st in zip(params["start_indices"], params["limit_indices"],
                                                                   strides))]
    if name == "concatenate":
        return np.concatenate(ids, axis=params["dimension"])
    if name == "stack":
        return np.stack(ids, axis=params["axis"])
    if name == "broadcast_in_dim":
        shape, dims = tuple(params["shape"]), tuple(params["broadcast_dimensions"])
        expanded = np.reshape(ids[0], [ids[0].shape[dims.index(d)] if d in dims else 1 for d in range(len(shape))])
        return np.broadcast_to(expanded, shape)
    if name == "transpose":
        return np.transpose(ids[0], params["permutation"])
    if name == "rev":
        return np.flip(ids[0], axis=tuple(params["dimensions"]))
    if name == "pad":
        operand, padding = ids
        result = np.full(aval.shape, padding.reshape(-1)[0], dtype=complex)
        slices = []
        for (low, high, interior), size in zip(params["padding_config"], operand.shape):
            if low < 0 or high < 0:
                raise NotImplementedError("the C backend pads with non-negative widths only")
            slices.append(slice(low, low + (size - 1) * (interior + 1) + 1 if size else low, interior + 1))
        result[tuple(slices)] = operand
        return result
    raise _unknown_primitive(name)


def translate(closed_jaxpr, batched=None) -> tuple[str, list, list]:
    """C source of ``void jaxarm_program(const in0*, ..., out0*, ...)`` computing ``closed_jaxpr``, and the
    (shape, dtype) of its inputs and outputs.

    ``batched``: one bool per input. Given, the source also defines ``void jaxarm_batched(int64_t batch,
    ...)``, which runs the program on ``batch`` rows: the batched inputs and every output then have a
    leading axis of ``batch`` rows, each the program's shape (which has a leading axis of 1). This is the
    vmapped program run one arm at a time, and its source is the same for every batch size; C compilers
    build the loop-free batch-1 program several times faster than one with a loop per primitive.
    """
    translator = _Translator()
    out = translator.out
    inputs = [_Value(v.aval.shape, v.aval.dtype, base=f"in{k}") for k, v in enumerate(closed_jaxpr.jaxpr.invars)]
    results = translator.closed(closed_jaxpr, inputs)
    output_avals = [v.aval for v in closed_jaxpr.jaxpr.outvars]
    for k, (aval, value) in enumerate(zip(output_avals, results)):
        out.copy(_Value(aval.shape, aval.dtype, base=f"out{k}"), value)
    if out.stack_bytes > _STACK_LIMIT:
        raise NotImplementedError(f"the C backend's program needs {out.stack_bytes} bytes of local arrays "
                                  f"(limit {_STACK_LIMIT}); use a smaller batch or the XLA backend")
    parameters = [f"const {_c_type(v.dtype)}* in{k}" for k, v in enumerate(inputs)]
    parameters += [f"{_c_type(a.dtype)}* out{k}" for k, a in enumerate(output_avals)]
    source = [_PRELUDE, *out.statics, f"void jaxarm_program({', '.join(parameters)}) {{", *out.lines, "}", ""]
    if batched is not None:
        if len(batched) != len(inputs):
            raise ValueError(f"translate: batched has {len(batched)} entries; the program has {len(inputs)} inputs")
        for k, value in enumerate([v for v, b in zip(inputs, batched) if b] + output_avals):
            if not value.shape or value.shape[0] != 1:
                raise ValueError(f"translate: a batched argument has shape {tuple(value.shape)}; expected (1, ...)")
        rows = [f"in{k} + b * {v.size}" if b else f"in{k}" for k, (v, b) in enumerate(zip(inputs, batched))]
        rows += [f"out{k} + b * {int(np.prod(a.shape, dtype=int))}" for k, a in enumerate(output_avals)]
        source += [f"void jaxarm_batched(int64_t batch, {', '.join(parameters)}) {{",
                   f"  for (int64_t b = 0; b < batch; ++b) jaxarm_program({', '.join(rows)});", "}", ""]
    signature = ([(v.shape, v.dtype) for v in inputs], [(tuple(a.shape), np.dtype(a.dtype)) for a in output_avals])
    return "\n".join(source), *signature


# ---- building and loading -----------------------------------------------------------------------------------------
# -O2: a few seconds more to build than -O1 for a step that runs faster; the library is built
# once per program and cached (docs/simulator.md, "Latency", has the figures).
_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-fno-math-errno")


def _cache_directory() -> str:
    root = os.environ.get("JAXARM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "jaxarm")
    return os.path.join(root, "c")


def _check_private(path: str) -> None:
    """Refuse a cache folder another user could write into: a library there would run in this process.

    Raises:
        UntrustedCacheError: ``path`` is not owned by this user, or is group- or world-writable.
    """
    from jaxarm.errors import UntrustedCacheError

    info = os.stat(path)
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        raise UntrustedCacheError(
            f"backend='c': its build cache {path!r} is owned by uid {info.st_uid}, not by this user "
            f"(uid {os.getuid()}); a shared library there would be loaded into this process. Set "
            "JAXARM_CACHE_DIR to a folder of your own")
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UntrustedCacheError(
            f"backend='c': its build cache {path!r} is writable by others (mode {stat.S_IMODE(info.st_mode):o}); "
            f"a shared library there would be loaded into this process. Run `chmod go-w {path}` or set "
            "JAXARM_CACHE_DIR to a private folder")


def _private_directory(path: str) -> None:
    """Create ``path`` (mode 0700) and its parent if missing, then ``_check_private`` both."""
    parent = os.path.dirname(path)
    for folder in (parent, path):
        try:
            if folder == parent:
                os.makedirs(os.path.dirname(parent) or ".", exist_ok=True)  # e.g. ~/.cache (not checked)
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
        except OSError as error:
            raise RuntimeError(f"backend='c': cannot write its build cache {folder!r} ({error}); set "
                               "JAXARM_CACHE_DIR to a writable directory") from None
        _check_private(folder)


def _sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _verified(entry: str) -> str:
    """The library of a cache entry (``<digest>/program.so``), after checking the entry's folder and
    the library's SHA-256 against the one recorded when it was built (``program.so.sha256``).

    Raises:
        UntrustedCacheError: the folder is not private, or the hash is missing or differs (a library
            planted or damaged after the build).
    """
    from jaxarm.errors import UntrustedCacheError

    _check_private(entry)
    library = os.path.join(entry, "program.so")
    try:
        with open(library + ".sha256") as f:
            recorded = f.read().strip()
        actual = _sha256(library)
    except OSError as error:
        raise UntrustedCacheError(f"backend='c': the cached build {entry!r} is incomplete ({error}); it was "
                                  f"not built by jaxarm or is damaged: delete {entry!r} to rebuild") from None
    if actual != recorded:
        raise UntrustedCacheError(
            f"backend='c': the cached library {library!r} has SHA-256 {actual[:16]}..., not the "
            f"{_short_hash(recorded)} recorded when it was built: it was replaced or damaged, and is not "
            f"loaded. Delete {entry!r} to rebuild it")
    return library


def _short_hash(text: str) -> str:
    return (text[:16] + "...") if len(text) == 64 else repr(text[:70])


def build(source: str) -> str:
    """Path of the shared library built from ``source``, cached by its hash (built once per program).

    The cache (``$JAXARM_CACHE_DIR/c``, default ``~/.cache/jaxarm/c``) holds one folder per program,
    ``<digest>/program.so`` and ``program.so.sha256``, moved into place whole (``os.rename`` of the
    build folder: atomic, and the first of two concurrent builds wins). A cached library is loaded only
    from folders owned by this user and not group/world-writable, and only if its SHA-256 is the one
    recorded at build time.

    Raises:
        RuntimeError: no C compiler, the compiler failed, or the cache is not writable.
        UntrustedCacheError: a cache folder or library failed the checks above.
    """
    requested = os.environ.get("CC")
    compiler = shutil.which(requested) if requested else (shutil.which("cc") or shutil.which("gcc")
                                                          or shutil.which("clang"))
    if compiler is None:
        found = f"$CC={requested!r} is not an executable" if requested else "none of cc, gcc or clang was found"
        raise RuntimeError(f"backend='c' needs a C compiler: {found} (install one, e.g. `apt install gcc`, "
                           "or use backend='xla')")
    digest = hashlib.sha256((source + " ".join(_FLAGS) + compiler).encode()).hexdigest()[:24]
    directory = _cache_directory()
    _private_directory(directory)
    entry = os.path.join(directory, digest)
    if os.path.isdir(entry):
        return _verified(entry)
    try:
        work = tempfile.mkdtemp(dir=directory, prefix=".build-")  # mode 0700
    except OSError as error:
        raise RuntimeError(f"backend='c': cannot write its build cache {directory!r} ({error}); set "
                           "JAXARM_CACHE_DIR to a writable directory") from None
    try:
        c_file, library = os.path.join(work, "program.c"), os.path.join(work, "program.so")
        with open(c_file, "w") as f:
            f.write(source)
        run = subprocess.run([compiler, *_FLAGS, "-o", library, c_file, "-lm"], capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError(f"backend='c': {compiler} failed on the generated program "
                               f"(exit {run.returncode}):\n{run.stderr[-2000:]}")
        with open(library + ".sha256", "w") as f:
            f.write(_sha256(library) + "\n")
        try:
            os.rename(work, entry)  # atomic; fails if a concurrent build already put its folder there
        except OSError:
            if not os.path.isdir(entry):
                raise
    finally:
        if os.path.isdir(work):
            shutil.rmtree(work, ignore_errors=True)
    return _verified(entry)


class CProgram:
    """A closed jaxpr compiled to C: ``program.function(*input_addresses, *output_addresses)`` with raw
    pointers (``numpy_array.ctypes.data``) of C-contiguous arrays of the shapes and dtypes in
    ``inputs``/``outputs``; with ``batched`` (see ``translate``), ``program.batched_function(batch, ...)``
    on ``batch`` rows."""

    def __init__(self, closed_jaxpr, batched=None):
        source, self.inputs, self.outputs = translate(closed_jaxpr, batched)
        self.source, self.batched = source, batched
        self.library_path = build(source)
        self._library = ctypes.CDLL(self.library_path)
        arity = len(self.inputs) + len(self.outputs)
        self.function = self._load("jaxarm_program", [ctypes.c_void_p] * arity)
        if batched is not None:
            self.batched_function = self._load("jaxarm_batched", [ctypes.c_int64] + [ctypes.c_void_p] * arity)

    def _load(self, name, argtypes):
        function = getattr(self._library, name)
        function.argtypes, function.restype = argtypes, None
        return function

    def __call__(self, *arrays):
        """NumPy in, NumPy out (checked; the fast path calls ``self.function`` with addresses)."""
        if len(arrays) != len(self.inputs):
            raise TypeError(f"CProgram: {len(arrays)} arguments; expected {len(self.inputs)}")
        converted = []
        for k, (array, (shape, dtype)) in enumerate(zip(arrays, self.inputs)):
            array = np.ascontiguousarray(array, dtype=dtype)
            if array.shape != tuple(shape):
                raise ValueError(f"CProgram: argument {k} has shape {array.shape}; expected {tuple(shape)}")
            converted.append(array)
        results = [np.empty(shape, dtype) for shape, dtype in self.outputs]
        self.function(*[a.ctypes.data for a in converted], *[r.ctypes.data for r in results])
        return results
