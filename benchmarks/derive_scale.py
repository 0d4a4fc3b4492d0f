"""Derivation, emission and C compilation time against the number of modes.

    python benchmarks/derive_scale.py [--n 1 2 4 8 10 12 16] [--out out/derive_scale]

clamped-mass basis, all effects. Writes derive_scale.json and derive_scale.png.
Models go to a temporary folder (nothing in generated/ changes) and the C is
compiled into a fresh cache so every compile is real.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1, 2, 4, 6, 8, 10, 12, 14, 16])
    ap.add_argument("--out", default="out/derive_scale")
    args = ap.parse_args(argv)
    os.environ["AXBEAM_CACHE"] = tempfile.mkdtemp(prefix="axbeam-cache-")
    from axbeam.derive.codegen import generate, model_spec
    from axbeam.derive.lagrangian import EFFECTS

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.n:
            t0 = time.perf_counter()
            g = generate(model_spec("clamped-mass", True, n, EFFECTS), tmp)
            total = time.perf_counter() - t0
            fn = g.manifest["functions"]
            row = {"n": n, **g.manifest["timing"], "total_s": round(total, 2),
                   "c_bytes": g.c_file.stat().st_size,
                   "ops_rhs_prescribed": fn["rhs_prescribed"]["operations"],
                   "ops_rhs_force": fn["rhs_force"]["operations"],
                   "ops_jac_rhs_force": fn["jac_rhs_force"]["operations"],
                   "coefficients": len(g.manifest["coefficients"])}
            rows.append(row)
            print(json.dumps(row), flush=True)
    (out / "derive_scale.json").write_text(json.dumps(rows, indent=1))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    ns = [r["n"] for r in rows]
    for key, label in [("derive_s", "sympy derivation"), ("emit_s", "CasADi emission"), ("compile_s", "gcc -O2")]:
        ax.loglog(ns, [max(r[key], 1e-3) for r in rows], "o-", label=label)
    ax.set_xlabel("modes n")
    ax.set_ylabel("time [s]")
    ax.set_title("Model generation cost (clamped-mass, all effects)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "derive_scale.png", dpi=120)
    print(f"wrote {out / 'derive_scale.json'} and {out / 'derive_scale.png'}")


if __name__ == "__main__":
    main()
