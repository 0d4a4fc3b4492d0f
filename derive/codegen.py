"""Write a derived model into generated/<key>/ and compile its C into a cache.

generated/<key>/ holds source, not binaries (SymForce's practice):
  model.casadi   the CasADi Functions (named inputs and outputs), loaded by the runtime
  <prefix>.c/.h  the same Functions as C, every symbol prefixed with the model name
  manifest.json  what went in (basis, n, effects), versions, operation counts, timings
Regeneration is byte-identical except the manifest's "timing" block.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ..errors import BuildError
from .spec import GENERATOR_VERSION, PARAMETERS, model_key, model_spec  # noqa: F401 (model_spec re-exported)

GENERATED_DIR = Path(__file__).resolve().parent.parent / "generated"
CC = os.environ.get("CC", "gcc")
CFLAGS = ["-O2", "-fPIC", "-shared"]
# evaluated once per table node from Python (CasADi's VM), never per step: kept out of the C
NOT_IN_C = ("coefficients",)


def c_prefix(key: str) -> str:
    return "axb_" + key.rsplit("-", 1)[-1] + "_"


@dataclass(frozen=True)
class Generated:
    """Where a generated model went."""

    key: str
    folder: Path
    manifest: dict

    @property
    def c_file(self) -> Path:
        return self.folder / (c_prefix(self.key) + "model.c")


def generate(spec: dict, folder: Path | None = None, progress=None) -> Generated:
    """Derive, emit and write the model for `spec` (from model_spec).

    progress(stage) is called as each stage starts (derive, emit, C code, compile)."""
    progress = progress or (lambda stage: None)
    from . import emit, lagrangian
    import sympy

    key = model_key(spec)
    folder = Path(folder or GENERATED_DIR) / key
    progress("sympy derivation")
    t0 = time.perf_counter()
    d = lagrangian.derive(spec["n"], spec["basis"], spec["l_dependent"], spec["effects"])
    t_derive = time.perf_counter() - t0
    progress("CasADi functions")
    t0 = time.perf_counter()
    fns = emit.build_functions(d)
    t_emit = time.perf_counter() - t0
    prefix = c_prefix(key)

    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".gen-", dir=folder.parent))   # same filesystem: atomic rename
    try:
        progress("C code")
        ser = ca.FileSerializer(str(tmp / "model.casadi"))
        ser.pack([fns[name] for name in sorted(fns)])
        del ser
        cg = ca.CodeGenerator(prefix + "model.c", {"with_header": True, "prefix": prefix})
        for name in sorted(fns):
            if name not in NOT_IN_C:    # exported as <prefix><name>, so several models link together
                f = fns[name]
                cg.add(ca.Function(prefix + name, f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out()))
        cg.generate(str(tmp) + os.sep)
        banner = (f"/* axbeam generated model {key}: basis {spec['basis']}, n = {spec['n']}, "
                  f"effects {', '.join(spec['effects']) or 'none'}.\n"
                  f"   Made by axbeam.derive (generator {GENERATOR_VERSION}) from MODEL.md's energies; "
                  f"regenerate with `axbeam derive SCENE.toml`. Do not edit. */\n")
        for suffix in (".c", ".h"):
            path = tmp / (prefix + "model" + suffix)
            body = path.read_text()
            if suffix == ".h":
                guard = prefix.upper() + "MODEL_H"
                P = prefix.upper()
                sizes = (f"#define {P}N {spec['n']}              /* modes */\n"
                         f"#define {P}NQ {spec['n'] + 1}             /* q = (l, xi), qd = (U, xidot) */\n"
                         f"#define {P}NCOEF {len(d.coefficients)}        /* coef: tabulated coefficients at l */\n"
                         f"#define {P}NP {len(PARAMETERS)}              /* p = (rho_A, EI, l0, M_L, J_L, g, kv) */\n")
                body = f"#ifndef {guard}\n#define {guard}\n{sizes}{body}#endif /* {guard} */\n"
            path.write_text(banner + body)
        (tmp / "Makefile").write_text(MAKEFILE.format(prefix=prefix))
        (tmp / "example.c").write_text(EXAMPLE.format(prefix=prefix, P=prefix.upper(), key=key))
        manifest = {
            "key": key,
            "spec": spec,
            "versions": {"sympy": sympy.__version__, "casadi": ca.__version__},
            "c_prefix": prefix,
            "functions": {name: {"inputs": f.name_in(), "outputs": f.name_out(),
                                 "operations": int(f.n_instructions())} for name, f in sorted(fns.items())},
            "coefficients": [[int(c.args[0]), int(c.args[1])] for c in d.coefficients],
            "shapes": [list(shape_key_json(s)) for s in d.shapes],
            "parameters": list(PARAMETERS),
            "timing": {"derive_s": round(t_derive, 3), "emit_s": round(t_emit, 3)},
        }
        progress(f"{CC} {CFLAGS[0]}")
        t0 = time.perf_counter()
        compile_library(tmp / (prefix + "model.c"))
        manifest["timing"]["compile_s"] = round(time.perf_counter() - t0, 3)
        manifest["compiler"] = {"cc": CC, "flags": CFLAGS}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        if folder.exists():
            shutil.rmtree(folder)
        os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return Generated(key, folder, manifest)


def shape_key_json(s):
    from .expansion import shape_key
    return shape_key(s)


def cache_dir() -> Path:
    root = os.environ.get("AXBEAM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "axbeam")
    return Path(root)


def compile_library(c_file: Path) -> Path:
    """Compile a C file into cache/<content hash>.so (atomic; a stale library is never loaded)."""
    source = Path(c_file).read_bytes()
    digest = hashlib.sha256(source + " ".join([CC, *CFLAGS, platform.machine()]).encode()).hexdigest()[:16]
    out = cache_dir() / f"{Path(c_file).stem}-{digest}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    cmd = [CC, *CFLAGS, str(c_file), "-o", str(tmp), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BuildError(f"compiling {c_file.name} failed: {' '.join(cmd)}\n{res.stderr.strip()}")
    os.replace(tmp, out)
    return out


MAKEFILE = """# Build the model as a shared library and the example program (axbeam generated; do not edit).
CC ?= gcc
CFLAGS ?= -O2 -fPIC
all: lib{prefix}model.so example
lib{prefix}model.so: {prefix}model.c {prefix}model.h
\t$(CC) $(CFLAGS) -shared $< -o $@ -lm
example: example.c {prefix}model.c {prefix}model.h
\t$(CC) $(CFLAGS) example.c {prefix}model.c -o $@ -lm
clean:
\trm -f lib{prefix}model.so example
"""

EXAMPLE = """/* Evaluate the mass matrix and the tip deflection of model {key} at one state.
   Reads the {P}NCOEF coefficients at l from stdin (e.g. written by
   `python -c "import axbeam.runtime.simulate as s, axbeam; ..."`, see README) and prints M.
   Generated by axbeam; do not edit. */
#include <stdio.h>
#include "{prefix}model.h"

int main(void) {{
  double q[{P}NQ] = {{1.5}}, coef[{P}NCOEF], p[{P}NP] = {{0.5, 100.0, 3.0, 0.125, 0.0, 0.0, 0.0}};
  double M[{P}NQ * {P}NQ], tip;
  for (int i = 0; i < {P}NCOEF; ++i)
    if (scanf("%lf", &coef[i]) != 1) {{ fprintf(stderr, "need %d coefficients on stdin\\n", {P}NCOEF); return 2; }}
  q[1] = 0.01;                                     /* xi_1 */
  const double *arg[3] = {{q, coef, p}};
  double *res[1] = {{M}};
  if ({prefix}mass(arg, res, 0, 0, 0)) return 1;
  res[0] = &tip;
  if ({prefix}tip(arg, res, 0, 0, 0)) return 1;
  for (int i = 0; i < {P}NQ; ++i) {{
    for (int j = 0; j < {P}NQ; ++j) printf(" % .10e", M[i + {P}NQ * j]);
    printf("\\n");
  }}
  printf("tip = %.10e\\n", tip);
  return 0;
}}
"""
