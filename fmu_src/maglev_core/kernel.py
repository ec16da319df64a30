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

__all__ = ["matvec"]


def matvec(M):
    """``f(z) -> [row . z for row in M]`` (lists of floats) for a fixed matrix ``M`` (rows of
    finite numbers, at least one column); ``f.rows`` is ``M`` as tuples of floats."""
    rows = tuple(tuple(float(c) for c in row) for row in M)
    m = len(rows[0]) if rows else 0
    if any(len(row) != m for row in rows) or (rows and m == 0):
        raise ValueError("matvec: the rows must have one length > 0")
    if not all(math.isfinite(c) for row in rows for c in row):
        raise ValueError("matvec: the matrix must be finite")
    names = [f"z{j}" for j in range(m)]
    body = ", ".join(" + ".join(f"{c!r} * {z}" for c, z in zip(row, names)) for row in rows)
    unpack = f"    {', '.join(names)}, = z\n" if m else ""
    source = f"def matvec(z):\n{unpack}    return [{body}]\n"
    scope = {}
    exec(compile(source, "<matvec>", "exec"), scope)       # noqa: S102 (numbers only)
    f = scope["matvec"]
    f.rows = rows
    return f
