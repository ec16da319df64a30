"""Matrix-vector products of fixed matrices as straight-line Python.

A sampled law or a plant step is ``out = M z`` with ``M`` fixed after the design and ``z`` a
short list of floats. Python loops (``sum(map(mul, row, z))``) spend most of their time in
the interpreter's machinery, not in the arithmetic; :func:`matvec` compiles ``M`` once into
a function whose body is the products written out, about three times faster for the sizes of
this field.

The arithmetic is the plain left-to-right sum ``m0 z0 + m1 z1 + ...`` of the rows, as in the
native flavour's C loops, and independent of the Python version (``sum`` of floats changed
to a compensated sum in Python 3.12).
"""

import math

__all__ = ["matvec", "exceeds"]


def matvec(M, split=None):
    """``f(z) -> [row . z for row in M]`` (lists of floats) for a fixed matrix ``M`` (rows of
    finite numbers, at least one column); ``f.rows`` is ``M`` as tuples of floats.

    ``split=(k, r)``: ``f(a, b) -> (out[:r], out[r:])`` with ``z = a + b`` (``a`` of length
    ``k``): the same sums, without joining the inputs and slicing the output (a sampled law's
    ``[u; s_next] = M [s; w]``)."""
    rows = tuple(tuple(float(c) for c in row) for row in M)
    m = len(rows[0]) if rows else 0
    if any(len(row) != m for row in rows) or (rows and m == 0):
        raise ValueError("matvec: the rows must have one length > 0")
    if not all(math.isfinite(c) for row in rows for c in row):
        raise ValueError("matvec: the matrix must be finite")
    names = [f"z{j}" for j in range(m)]
    sums = [" + ".join(f"{c!r} * {z}" for c, z in zip(row, names)) for row in rows]
    if split is None:
        unpack = f"    {', '.join(names)}, = z\n" if m else ""
        source = f"def matvec(z):\n{unpack}    return [{', '.join(sums)}]\n"
    else:
        k, r = split
        if not (0 < k < m and 0 <= r <= len(rows)):
            raise ValueError(f"matvec: split {split} does not fit a {len(rows)} x {m} matrix")
        source = (f"def matvec(a, b):\n    {', '.join(names[:k])}, = a\n"
                  f"    {', '.join(names[k:])}, = b\n"
                  f"    return [{', '.join(sums[:r])}], [{', '.join(sums[r:])}]\n")
    scope = {}
    exec(compile(source, "<matvec>", "exec"), scope)       # noqa: S102 (numbers only)
    f = scope["matvec"]
    f.rows = rows
    return f


def exceeds(rows, limits):
    """``f(z) -> bool``: whether any ``|row . z| >= limit`` (rows of finite numbers, limits
    finite and > 0), compiled once like :func:`matvec`; a zero coefficient's term is left
    out (adding 0.0 changes no sum's magnitude)."""
    rows = tuple(tuple(float(c) for c in row) for row in rows)
    limits = tuple(float(t) for t in limits)
    if len(rows) != len(limits) or not rows:
        raise ValueError("beyond: one limit per row, at least one row")
    m = len(rows[0])
    if any(len(row) != m for row in rows) or m == 0:
        raise ValueError("beyond: the rows must have one length > 0")
    if not all(math.isfinite(c) for row in rows for c in row) or not all(
            math.isfinite(t) and t > 0 for t in limits):
        raise ValueError("beyond: finite rows and finite limits > 0")
    names = [f"z{j}" for j in range(m)]
    tests = []
    for row, limit in zip(rows, limits):
        terms = [z if c == 1.0 else f"{c!r} * {z}" for c, z in zip(row, names) if c != 0.0]
        tests.append(f"abs({' + '.join(terms) or '0.0'}) >= {limit!r}")
    source = f"def exceeds(z):\n    {', '.join(names)}, = z\n    return {' or '.join(tests)}\n"
    scope = {}
    exec(compile(source, "<exceeds>", "exec"), scope)       # noqa: S102 (numbers only)
    return scope["exceeds"]
