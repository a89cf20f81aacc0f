#!/usr/bin/env python3
"""Inertia and the reduced Hessian of recorded KKT matrices (a diagnostic, numpy + scipy).

Record the factorizations of a solve with the built-in linear solver, then read them here:

    UAVTRAJ_KKT_RECORD=/tmp/cold.bin cargo run --release -p planner --example receding -- 16
    python3 benches/kkt/reduced_hessian.py /tmp/cold.bin --nx 104 --ns 76 --nc 58 --calls 0:154 --show 60,61

Ipopt's augmented system is ordered x (nx), slacks s (ns), equality multipliers (nc), inequality
multipliers (ns). For every call the script prints one character: '.' when the matrix has the
inertia Ipopt wants (nx + ns positive, nc + ns negative eigenvalues), 'x' when it has more negative
ones (Ipopt then raises its Hessian perturbation and factorizes again). For the calls in --show it
prints the lowest eigenvalues of the reduced Hessian Zᵀ (W + J_dᵀ Σ_s J_d) Z, Z a basis of the
null space of the equality Jacobian J_c, and the variables that carry the lowest eigenvector,
named after `planner::transcription::Layout` for one phase of N + 1 nodes (x, u per node and axis,
then T and S).
"""
import argparse
import struct

import numpy as np
import scipy.linalg as sl


def read(path, first, last):
    data = open(path, "rb").read()
    o, k, calls = 0, 0, []
    while o < len(data) and k < last:
        n, nz = struct.unpack_from("<QQ", data, o)
        o += 16
        irn = np.frombuffer(data, dtype="<i4", count=nz, offset=o)
        o += 4 * nz
        icn = np.frombuffer(data, dtype="<i4", count=nz, offset=o)
        o += 4 * nz
        a = np.frombuffer(data, dtype="<f8", count=nz, offset=o)
        o += 8 * nz + 4 * n + 16  # values, then the pivot order and u, zero (not needed)
        if k >= first:
            calls.append((k, n, irn, icn, a))
        k += 1
    return calls


def dense(n, irn, icn, a):
    m = np.zeros((n, n))
    for r, c, v in zip(irn, icn, a):
        if 1 <= r <= n and 1 <= c <= n:
            m[r - 1, c - 1] += v
            if r != c:
                m[c - 1, r - 1] += v
    return m


def name(j, nodes):
    if j < 3 * nodes:
        return "x%d.%d" % (j // 3, j % 3)
    if j < 6 * nodes:
        k = j - 3 * nodes
        return "u%d.%d" % (k // 3, k % 3)
    return ["T", "S"][j - 6 * nodes] if j - 6 * nodes < 2 else "v%d" % j


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("record")
    p.add_argument("--nx", type=int, required=True, help="variables")
    p.add_argument("--ns", type=int, required=True, help="inequality rows (slacks)")
    p.add_argument("--nc", type=int, required=True, help="equality rows")
    p.add_argument("--calls", default="0:200", help="range FIRST:LAST of calls to read")
    p.add_argument("--show", default="", help="comma-separated calls to analyse")
    args = p.parse_args()
    first, last = (int(v) for v in args.calls.split(":"))
    nx, ns, nc = args.nx, args.ns, args.nc
    nodes = (nx - 2) // 6
    calls = read(args.record, first, last)
    want_neg = nc + ns
    marks = []
    mats = {}
    for k, n, irn, icn, a in calls:
        if n != nx + 2 * ns + nc:
            raise SystemExit(f"call {k}: order {n}, expected nx + 2 ns + nc = {nx + 2 * ns + nc}")
        m = dense(n, irn, icn, a)
        neg = int((np.linalg.eigvalsh(m) < 0).sum())
        marks.append("." if neg == want_neg else "x")
        mats[k] = (m, neg)
    print("".join(marks))
    print(f"{marks.count('x')} of {len(marks)} calls with too many negative eigenvalues")
    X = slice(0, nx)
    S = slice(nx, nx + ns)
    C = slice(nx + ns, nx + ns + nc)
    D = slice(nx + ns + nc, nx + 2 * ns + nc)
    for k in [int(v) for v in args.show.split(",") if v]:
        m, neg = mats[k]
        h = m[X, X] + m[D, X].T @ np.diag(np.diag(m[S, S])) @ m[D, X]
        z = sl.null_space(m[C, X])
        ev, vec = np.linalg.eigh(z.T @ h @ z)
        v = z @ vec[:, 0]
        top = np.argsort(-np.abs(v))[:10]
        print(f"call {k}: {neg} negative eigenvalues; reduced Hessian's lowest {np.array2string(ev[:4], precision=5)}")
        print("  its eigenvector: " + ", ".join(f"{name(j, nodes)} {v[j]:+.2f}" for j in top))


if __name__ == "__main__":
    main()
