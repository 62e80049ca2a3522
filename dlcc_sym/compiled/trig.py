"""sin and cos as plain SX arithmetic, and the rewrite of an SX Function that puts them in place of OP_SIN/OP_COS.

Why: CasADi's VM, its generated C and the SIMD lanes (`lanes.py`) must give the same bits. With sin/cos as libm
calls, the lanes had to call libm once per lane (glibc's sincos and the gathering around it were ~60 % of a lane
step's instructions).
Written as +, −, ×, floor and selects, the same IEEE operations run everywhere (bit-equality by construction, no
libm trig at all) and the lanes do them four designs at a time.

The algorithm is fdlibm's (FreeBSD, musl) without its branches, constants from their bit patterns:
* fn = floor(x·2/π + 0.5) (CasADi folds the usual `(t + 1.5·2^52) − 1.5·2^52` away; floor survives);
* Cody–Waite reduction in the three rounds of musl's `__rem_pio2` medium case, all three always: y0 + y1 =
  x − fn·π/2 to ~151 bits, the products fn·pio2_k exact for |fn| ≤ 2^20;
* FreeBSD's `__sin(y0, y1, 1)` and `__cos(y0, y1)` polynomials on [−π/4, π/4];
* the quadrant q = fn mod 4 (exact) rotates (sin y, cos y) by q·π/2 through products with 0 and ±1 and a sum
  whose other term is a zero: exact, signed zeros included (sin(−0) = −0), NaN propagating.
Valid for |x| ≤ 2^19·π/2 (`LIMIT`, ~8.2e5 rad); beyond it, and for ±inf and NaN, both are NaN (a kernel then
reports its point as non-finite), never a wrong finite number. Accuracy: under 0.77 ulp, measured
(tests/compiled/test_trig.py, docs/codegen.md "sin and cos").
"""

from __future__ import annotations

import functools
import math
import struct

import casadi as ca
from casadi import _casadi as _cx


def _d(bits: str) -> float:
    """The double with these 16 hex digits (big-endian), e.g. musl's "0x3FE45F30, 0x6DC9C883" as "3FE45F306DC9C883"."""
    return struct.unpack(">d", bytes.fromhex(bits))[0]


# musl src/math/__rem_pio2.c
INVPIO2 = _d("3FE45F306DC9C883")
PIO2_1 = _d("3FF921FB54400000")  # the first 33 bits of π/2
PIO2_2 = _d("3DD0B4611A600000")  # the next 33 bits
PIO2_3 = _d("3BA3198A2E000000")  # the next 33
PIO2_3T = _d("397B839A252049C1")  # π/2 − pio2_1 − pio2_2 − pio2_3
# musl src/math/__sin.c
S1, S2, S3 = _d("BFC5555555555549"), _d("3F8111111110F8A6"), _d("BF2A01A019C161D5")
S4, S5, S6 = _d("3EC71DE357B1FE7D"), _d("BE5AE5E68A2B9CEB"), _d("3DE5D93A5ACFD57C")
# musl src/math/__cos.c
C1, C2, C3 = _d("3FA555555555554C"), _d("BF56C16C16C15177"), _d("3EFA01A019CB1590")
C4, C5, C6 = _d("BE927E4F809C52AD"), _d("3E21EE9EBDB4B1C4"), _d("BDA8FAE9BE8838D4")

LIMIT = 2.0 ** 19 * (math.pi / 2)
"""Largest |x| the kernels' sin/cos accept (musl's medium case, halved); beyond it they are NaN."""


def _keep(c: ca.SX, v: ca.SX) -> ca.SX:
    """c ? v : +0 (C's truth: NaN is true), CasADi's if_else_zero."""
    return ca.SX.binary(ca.OP_IF_ELSE_ZERO, c, v)


def _reduce(x: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """fn, y0, y1 with y0 + y1 ≈ x − fn·π/2, |y0| ≲ π/4; fn is NaN beyond `LIMIT` (and for inf, NaN)."""
    bad = _keep(ca.fabs(x) > LIMIT, ca.SX(math.nan))  # +0 in range: fn + 0 is fn (fn is never −0)
    fn = ca.floor(x * INVPIO2 + 0.5) + bad
    r = x - fn * PIO2_1  # exact: fn·pio2_1 is, and x is within a factor 2 of it (Sterbenz) or fn = 0
    errors = []
    for hi in (PIO2_2, PIO2_3):  # musl's 2nd and 3rd rounds: r − hi·fn, its rounding error exactly (Fast2Sum)
        t, p = r, fn * hi
        r = t - p
        errors.append((t - r) - p)
    # x − fn·π/2 = r + e2 + e3 − fn·pio2_3t. musl drops round 2's error when it goes on to round 3 (it does so only
    # on a cancellation, where round 2 is exact); always taking all rounds, we keep it
    w = (fn * PIO2_3T - errors[1]) - errors[0]
    y0 = r - w
    return fn, y0, (r - y0) - w


def _sin_kernel(x: ca.SX, y: ca.SX, z: ca.SX, w: ca.SX) -> ca.SX:
    """FreeBSD's __sin(x, y, iy=1) on |x + y| ≤ ~π/4, z = x², w = z² (shared with the cosine)."""
    r = (S2 + z * (S3 + z * S4)) + (z * w) * (S5 + z * S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * S1)


def _cos_kernel(x: ca.SX, y: ca.SX, z: ca.SX, w: ca.SX) -> ca.SX:
    """FreeBSD's __cos(x, y) on |x + y| ≤ ~π/4, z = x², w = z²."""
    r = z * (C1 + z * (C2 + z * C3)) + (w * w) * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w1 = 1.0 - hz
    return w1 + (((1.0 - w1) - hz) + (z * r - x * y))


def sincos(x: ca.SX) -> tuple[ca.SX, ca.SX]:
    """sin(x) and cos(x) of a scalar SX as SX arithmetic (module docstring): one reduction for both."""
    fn, y0, y1 = _reduce(x)
    z = y0 * y0
    w = z * z
    s, c = _sin_kernel(y0, y1, z, w), _cos_kernel(y0, y1, z, w)
    q = fn - 4.0 * ca.floor(0.25 * fn)  # fn mod 4, exact
    h2 = 2.0 * ca.floor(0.5 * q)  # 0, 0, 2, 2
    sign = 1.0 - h2  # 1, 1, −1, −1
    odd = -(h2 - q)  # −0, 1, −0, 1
    # (cos, sin) of q·π/2: (1, −0), (0, 1), (−1, +0), (−0, −1). Each result is one exact product plus a zero
    # product, and a + (−0) = a for every a, so sin(±0) = ±0; elsewhere the value is not zero (|y| ≲ π/4 and
    # y = 0 only at x = 0), so the sign of the other zero does not matter. NaN propagates.
    sin_q, cos_q = sign * odd, sign * (1.0 - odd)
    return s * cos_q + c * sin_q, c * cos_q - s * sin_q


@functools.cache
def _sincos_function() -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("dlcc_sincos", [x], list(sincos(x)))


def has_trig(f: ca.Function) -> bool:
    """Whether an SX Function computes sin or cos."""
    return any(f.instruction_id(k) in (ca.OP_SIN, ca.OP_COS) for k in range(f.n_instructions()))


def rewrite(f: ca.Function) -> ca.Function:
    """`f` (an SX Function) with every sin/cos replaced by `sincos`'s arithmetic, sin and cos of one argument
    sharing one reduction; every other operation rebuilt as it was, on the same operands. Name, input and output
    names and sparsities are kept. Returns `f` itself if it has no sin/cos."""
    if not has_trig(f):
        return f
    return ca.Function(f.name(), *rewritten(f), f.name_in(), f.name_out())


def rewritten(f: ca.Function) -> tuple[list[ca.SX], list[ca.SX]]:
    """The inputs and outputs of `rewrite(f)` as SX expressions (fresh symbols with f's names and sparsities)."""
    syms = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs: list[list[ca.SX]] = [[ca.SX(0)] * f.nnz_out(i) for i in range(f.n_out())]
    work: dict[int, ca.SX] = {}
    pairs: dict[int, tuple[ca.SX, ca.SX]] = {}  # work slot of an argument -> (sin, cos), until that slot is written
    # CasADi's own entry points, not their Python wrappers: the loop runs once per instruction (~40 % of a cold
    # run's kernel building went to the wrappers); the same calls, so the same graph
    op_of, ins_of, out_of = _cx.Function_instruction_id, _cx.Function_instruction_input, _cx.Function_instruction_output
    unary, binary = _cx.SX_unary, _cx.SX_binary
    op_output, op_input, op_const, trig_ops = ca.OP_OUTPUT, ca.OP_INPUT, ca.OP_CONST, (ca.OP_SIN, ca.OP_COS)
    for k in range(f.n_instructions()):
        op, ins, out = op_of(f, k), ins_of(f, k), out_of(f, k)
        if op == op_output:
            outs[out[0]][out[1]] = work[ins[0]]
            continue
        if op == op_input:
            value = syms[ins[0]].nz[ins[1]]
        elif op == op_const:
            value = ca.SX(f.instruction_constant(k))
        elif op in trig_ops:
            if ins[0] not in pairs:  # `sincos` on this argument (an SX Function called on SX: its graph, inlined)
                pairs[ins[0]] = tuple(_sincos_function().call([work[ins[0]]]))
            value = pairs[ins[0]][op == ca.OP_COS]
        elif len(ins) == 1:
            value = unary(op, work[ins[0]])
        else:
            value = binary(op, work[ins[0]], work[ins[1]])
        pairs.pop(out[0], None)
        work[out[0]] = value
    results = [ca.SX(f.sparsity_out(i), ca.vertcat(*nz)) if nz else ca.SX(f.sparsity_out(i))
               for i, nz in enumerate(outs)]
    return syms, ca.cse(results)
