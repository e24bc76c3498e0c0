#!/usr/bin/env python3
"""The RFC min-kappa design in Rust (crates/rfc) against CVXPY + Clarabel, side by side.

    OPENBLAS_NUM_THREADS=1 python3 tools/rfc_vs_cvxpy.py [--shape rectangle] [--rust-mode generation]

For each shape: builds and runs the design bench of crates/rfc (`cargo bench -p rfc
--features solver --bench design`), which designs the team's RFC, verifies the certificate
and exports the design problem (A, C, every vertex's B_v and D_v, tau, margin, and the
diagonal congruence scaling crates/rfc applies to each LMI block) as TOML; then poses the
same LMIs, with the same scaling, in CVXPY from that export (eqs. lmi2 corrected, lmi_c1..c3, lmi_c4, as
crates/rfc/src/lmi.rs writes them; docs/rfc.md) and solves them with Clarabel through CVXPY.
The two runs are sequential, in one process tree, so they see the same machine load. It
prints both wall times (the Rust figure is the `design()` call: assembly, every solve and
the verification; the CVXPY figure is `problem.solve()`: canonicalisation and the solve),
the ratio and both kappas. Exit status 1 if a kappa differs by more than 1 % or the Rust
certificate does not verify. CVXPY and Clarabel come from PyPI: installed with pip when
missing (into the user site, or with --break-system-packages where pip refuses).

The rectangle costs about 2-4 minutes on the project's 2-core machine, so this is not a CI
step; docs/performance.md records a run.
"""

import argparse
import importlib
import os
import re
import site
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHAPES = ["prototype", "l_shape", "rectangle"]


def ensure_cvxpy():
    try:
        import clarabel  # noqa: F401
        import cvxpy  # noqa: F401
    except ImportError:
        pkgs = ["cvxpy", "clarabel"]
        base = [sys.executable, "-m", "pip", "install", "--quiet", "--user"]
        if subprocess.run(base + pkgs).returncode != 0:
            subprocess.run(base + ["--break-system-packages"] + pkgs, check=True)
        # A user site that did not exist when Python started is not on the path yet.
        site.addsitedir(site.getusersitepackages())
        importlib.invalidate_caches()


def cargo_bench_cmd(extra):
    return ["cargo", "bench", "-q", "-p", "rfc", "--features", "solver", "--bench", "design",
            "--"] + extra


def run_rust(shape, mode, export):
    """Runs the Rust design bench; returns the parsed RESULT lines."""
    out = subprocess.run(
        cargo_bench_cmd(["--shape", shape, "--mode", mode, "--export", str(export)]),
        cwd=ROOT, capture_output=True, text=True)
    sys.stdout.write(out.stdout)
    if out.returncode != 0:
        sys.stderr.write(out.stderr)
        sys.exit(f"the Rust design bench failed for {shape} (exit {out.returncode})")
    results = []
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            results.append(dict(kv.split("=", 1) for kv in line.split()[1:]))
    if not results:
        sys.exit(f"the Rust design bench printed no RESULT line for {shape}")
    return results


def cvxpy_design(path):
    """The LMIs of crates/rfc/src/lmi.rs in CVXPY; returns (kappa, wall s, solver s, status)."""
    import cvxpy as cp
    import numpy as np

    with open(path, "rb") as f:
        prob = tomllib.load(f)
    a = np.array(prob["a"])
    c = np.array(prob["c"])
    tau1, tau2, tau3 = prob["tau"]
    eps = prob["margin"]
    nx, nu = 12, 4
    q = cp.Variable((nx, nx), symmetric=True)
    r = cp.Variable((nu, nx))
    s = cp.Variable((nu, nu))
    t = cp.Variable()
    i_x, i_u = np.eye(nx), np.eye(nu)

    def psd(x, scale):
        # x >= 0 as crates/rfc imposes it: congruence with the exported diagonal scaling D
        # (same feasible set, balanced rows), symmetrised so CVXPY sees the symmetry
        dm = np.diag(scale)
        y = dm @ x @ dm
        return (y + y.T) / 2 >> 0

    cons = [
        psd(q - (1 + eps) * i_x, prob["scale_qlower"]),              # eq. (lmi_c4), Q > I
        psd(cp.bmat([[t * i_x, r.T], [r, i_u]]), prob["scale_gain"]),  # eq. (lmi_c4), gain
    ]
    for v in prob["vertices"]:
        b = np.array(v["b"])
        d = np.array(v["d"])
        w = a @ q - b @ r                                            # A_cl Q
        m = w + w.T                                                  # M_v
        off = b @ s.T - q @ c.T + r.T @ d.T
        ds = d @ s.T
        kyp = cp.bmat([[m, off], [off.T, -(ds + ds.T)]])             # eq. (lmi2), corrected
        cons.append(psd(-kyp - eps * np.eye(nx + nu), v["scale_kyp"]))
        cons.append(psd(-(m + 2 * tau1 * q) - eps * i_x, v["scale_c1"]))  # eq. (lmi_c1)
        cons.append(psd(m + 2 * tau2 * q - eps * i_x, v["scale_c2"]))     # eq. (lmi_c2)
        sect = cp.bmat([[tau3 * m, w - w.T], [w.T - w, tau3 * m]])   # eq. (lmi_c3), closed loop
        cons.append(psd(-sect - eps * np.eye(2 * nx), v["scale_sector"]))
    problem = cp.Problem(cp.Minimize(t), cons)
    t0 = time.perf_counter()
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-8, tol_gap_rel=1e-8, tol_feas=1e-8,
                  max_iter=200)
    wall = time.perf_counter() - t0
    kappa = float(np.sqrt(max(t.value, 0.0))) if t.value is not None else float("nan")
    return kappa, wall, problem.solver_stats.solve_time, problem.status, \
        problem.solver_stats.num_iters


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--shape", action="append", choices=SHAPES,
                    help="team (repeatable; default rectangle)")
    ap.add_argument("--rust-mode", default="generation", choices=["generation", "all", "both"],
                    help="Rust design: vertex generation (default), all vertices at once, both")
    args = ap.parse_args()
    shapes = args.shape or ["rectangle"]
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    ensure_cvxpy()
    import clarabel
    import cvxpy
    print(f"CVXPY {cvxpy.__version__}, Clarabel (Python) {clarabel.__version__}; "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    # build first, so that compiling is not timed
    subprocess.run(["cargo", "bench", "-q", "-p", "rfc", "--features", "solver", "--bench",
                    "design", "--no-run"], cwd=ROOT, check=True)
    failed = False
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for shape in shapes:
            export = Path(tmp) / f"{shape}.problem.toml"
            rust = run_rust(shape, args.rust_mode, export)
            kappa_py, wall_py, solve_py, status_py, it_py = cvxpy_design(export)
            print(f"CVXPY + Clarabel {shape}: {status_py}, {it_py} iterations, kappa "
                  f"{kappa_py:.6f}, {wall_py:.2f} s wall ({solve_py:.2f} s in Clarabel)")
            for r in rust:
                kr = float(r["kappa"])
                rel = kr / kappa_py - 1.0
                ratio = float(r["wall_s"]) / wall_py
                ok = abs(rel) <= 0.01 and r["verify"] == "true"
                failed |= not ok
                rows.append((shape, r["method"], float(r["wall_s"]), wall_py, ratio, kr,
                             kappa_py, rel, f"{r['active']}v/{r['blocks']}b", r["vertices"], ok))
    print()
    print(f"{'shape':<10} {'rust method':<18} {'rust s':>8} {'cvxpy s':>8} {'ratio':>6} "
          f"{'kappa rust':>12} {'kappa cvxpy':>12} {'rel':>9} {'active':>9} {'ok':<3}")
    for (shape, m, wr, wp, ratio, kr, kp, rel, act, nv, ok) in rows:
        print(f"{shape:<10} {m:<18} {wr:>8.2f} {wp:>8.2f} {ratio:>6.3f} {kr:>12.4f} "
              f"{kp:>12.4f} {rel:>+9.1e} {act:>9} {'yes' if ok else 'NO':<3}")
    print("ratio = Rust design wall time / CVXPY + Clarabel wall time (goal <= 0.333 for the "
          "rectangle)")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
