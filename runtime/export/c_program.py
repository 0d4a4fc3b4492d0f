"""`axbeam export SCENE --out DIR` (alias `export-c`): a scene's model as C with no Python at run time.

DIR receives a copy of the model's CasADi C (`<prefix>model.c/.h`), the scene's coefficient
table as static data with a Clenshaw evaluator (`<prefix>table.c/.h`), the scene's motion as a
small CasADi-generated function of t (`<prefix>motion.c/.h`: l, U, dU/dt for prescribed
motion, F for force-driven), the scene's plain-C API `<prefix>scene.h/.c` (double arrays only:
initial state, right-hand side, tip, length, with units), `simulate.c` (fixed-step RK4 of the
scene, printing CSV `t,tip` at the scene's output times) and a `Makefile` (`-Wall -Wextra -O2`;
default target `simulate`, also `lib<prefix>scene.a`). <prefix> is `axb_<model hash>_`.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import casadi as ca
import numpy as np


RK4_H_OMEGA = 0.05  # default RK4 step: h * omega_max(l_min) <= this (error per period ~ 1e-7)


def _refuse_out(out: Path) -> None:
    """The output-folder rule of `axbeam export`: outputs.check_folder's refusals (a symbolic link,
    a file, a path under a file, too long, unwritable) and a folder that is not new or empty."""
    from axbeam.runtime.outputs.files import check_new_or_empty

    check_new_or_empty(out, "export")


def _num(v: float) -> str:
    return repr(float(v))


MAX_SUBSTEPS = 10_000_000  # ./simulate's largest SUBSTEPS: time stays bounded, the step far above rounding


def _ident(text: str, most: int = 60) -> str:
    """User text for a C comment: sanitised to [A-Za-z0-9_] (never `*/`, a newline or a
    trigraph), so a scene name cannot end the comment and inject code."""
    import re

    return (re.sub(r"[^A-Za-z0-9_]", "_", str(text)) or "_")[:most]


def _c_string(text: str) -> str:
    """User text as C string data: printable ASCII as is except `"`, `\\`, `?` (trigraphs) and `/`
    (so no `*/`, `/*` or `//` appears even inside the string);
    every other byte of its UTF-8 as a three-digit octal escape."""
    out = []
    for b in str(text).encode("utf-8", "surrogateescape"):
        ch = chr(b)
        out.append(ch if 0x20 <= b < 0x7F and ch not in '"\\?/' else f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _table_files(prefix: str, P) -> tuple[str, str]:
    M = prefix.upper()
    tab = P.table
    C = np.asarray(tab.table.coefficients, float)
    rows, deg1 = C.shape
    lo, hi = tab.l_range
    slack = 1e-9 * max(hi - lo, hi)
    layout = "\n".join(
        f"     {c['name']:>5}: coef[{c['offset']}..{c['offset'] + c['nnz'] - 1}], "
        f"{c['nnz']} nonzeros of a {c['shape'][0]}x{c['shape'][1]} matrix"
        for c in P.model.manifest["coefficients"]
    )
    h = f"""/* Coefficient table of scene {_ident(P.scene.name)} for model {P.model.key} (axbeam export-c; do not edit).

   int {prefix}coef(double l, double *coef, double *dcoef)
     in   l      [m]  length outside the hub, {lo!r} <= l <= {hi!r} (slack {slack:.3g} m)
     out  coef   the {M}NCOEF = {rows} nonzeros of the model's coefficients at l, the `coef`
                 argument of every function in {prefix}model.h; coef[0 .. {M}NCOEF_DYNAMICS-1]
                 is what the right-hand sides read. Layout (column-major nonzeros of each
                 matrix, manifest.json "coefficients"):
{layout}
     out  dcoef  d coef / dl [coef units per m], or pass NULL
     returns 0, or 1 (coef untouched) when coef is NULL or l is outside the table's range or not a number:
     a Chebyshev interpolant extrapolates silently, so outside is an error.
   The table: Chebyshev series of degree {deg1 - 1} in x = (2 s - S_A - S_B)/(S_B - S_A), s = ln l,
   evaluated by Clenshaw's recurrence (and its derivative). The beam's numbers (rho_A, EI, l0,
   M_L, J_L, g, kv, alpha) are inside the table's values. */
#ifndef {M}TABLE_H
#define {M}TABLE_H
#define {M}TABLE_DEGREE {deg1 - 1}
#ifndef {M}NCOEF
#define {M}NCOEF {rows}      /* entries of coef (as in {prefix}model.h) */
#endif
#define {M}L_MIN {lo!r}      /* m */
#define {M}L_MAX {hi!r}      /* m */
#ifdef __cplusplus
extern "C" {{
#endif
int {prefix}coef(double l, double *coef, double *dcoef);
#ifdef __cplusplus
}}
#endif
#endif
"""
    body = ",\n".join("  {" + ", ".join(_num(v) for v in row) + "}" for row in C)
    c = f"""/* Coefficient table of scene {_ident(P.scene.name)} for model {P.model.key} (axbeam export-c; do not edit).
   See {prefix}table.h. */
#include <math.h>
#include <stddef.h>
#include "{prefix}table.h"

#define NROWS {rows}
#define NC {deg1}
static const double S_A = {_num(tab.table.a)}, S_B = {_num(tab.table.b)};   /* ln l range of x */
static const double L_LO = {lo!r}, L_HI = {hi!r}, SLACK = {slack!r};
static const double TABLE[NROWS][NC] = {{
{body}
}};

int {prefix}coef(double l, double *coef, double *dcoef) {{
  if (coef == NULL || !(l >= L_LO - SLACK && l <= L_HI + SLACK)) return 1;       /* also NaN */
  const double x = (2.0 * log(l) - S_A - S_B) / (S_B - S_A);
  const double dx_dl = 2.0 / ((S_B - S_A) * l);
  for (int i = 0; i < NROWS; ++i) {{
    const double *c = TABLE[i];
    double b1 = 0.0, b2 = 0.0, d1 = 0.0, d2 = 0.0;                   /* b_(k+1), b_(k+2), b' */
    for (int k = NC - 1; k >= 1; --k) {{
      const double b = c[k] + 2.0 * x * b1 - b2;
      const double d = 2.0 * b1 + 2.0 * x * d1 - d2;
      b2 = b1; b1 = b; d2 = d1; d1 = d;
    }}
    coef[i] = c[0] + x * b1 - b2;
    if (dcoef != NULL) dcoef[i] = (b1 + x * d1 - d2) * dx_dl;
  }}
  return 0;
}}
"""
    return h, c


def _motion_function(prefix: str, scene) -> ca.Function:
    from axbeam.tables import Tabulated

    tabulated = isinstance(scene.motion.l if scene.motion.axial == "prescribed" else scene.motion.F, Tabulated)
    S = ca.MX if tabulated else ca.SX  # a table (motion.l_table / F_table) indexes by MX only
    t = S.sym("t")
    if scene.motion.axial == "prescribed":
        l = scene.motion.l(t, ca)
        l = l if isinstance(l, S) else S(l)
        U = ca.jacobian(l, t)
        return ca.Function(prefix + "motion", [t], [l, U, ca.jacobian(U, t)], ["t"], ["l", "U", "Udot"])
    F = scene.motion.F(t, ca)
    F = F if isinstance(F, S) else S(F)
    return ca.Function(prefix + "motion", [t], [F], ["t"], ["F"])


def _default_substeps(P) -> int:
    """RK4 steps per output interval so that h * omega_max <= RK4_H_OMEGA at the shortest length."""
    from axbeam.runtime.control.ocp import omega_max

    try:
        omega = omega_max(P.scene, P.table.l_range[0])
    except Exception:  # no frequencies at that length (a root search that failed): a fixed count
        omega = None
    dt = P.scene.time.t_end / max(1, len(P.t_out) - 1)
    if omega is None or not math.isfinite(omega) or omega <= 0:
        return 10
    return max(1, math.ceil(dt * omega / RK4_H_OMEGA))


def _scene_files(prefix: str, P, substeps: int) -> tuple[str, str, str]:
    """(<prefix>scene.h, <prefix>scene.c, simulate.c): the scene's plain-C public API (double
    arrays only, no CasADi types) and the program that integrates it."""
    M = prefix.upper()
    pre = P.prescribed
    x0 = P.initial_state()
    x0 = x0[:-2]  # without the W, D accumulators
    n_out = len(P.t_out) - 1
    t_end = float(P.t_out[-1])
    x0s = ", ".join(_num(v) for v in x0)
    if pre:
        state = (
            "x = (xi [m] (N), xidot [m/s] (N)), 2N entries; the length follows the scene's motion.l: "
            "l(t) [m], U(t) [m/s], dU/dt(t) [m/s^2]"
        )
        rhs = f"""  double mo[3];
  if (call(&F_MOTION, (const double *[]){{&t}}, (double *[]){{&mo[0], &mo[1], &mo[2]}})) return 1;
  if ({prefix}coef(mo[0], coef, NULL)) return 2;
  return call(&F_RHS, (const double *[]){{&mo[1], &mo[2], x, x + N, coef}}, (double *[]){{xdot, NULL, NULL, NULL}});"""
        tip = f"""  double mo[3], q[NQ];
  if (call(&F_MOTION, (const double *[]){{&t}}, (double *[]){{&mo[0], &mo[1], &mo[2]}})) return 1;
  if ({prefix}coef(mo[0], coef, NULL)) return 2;
  q[0] = mo[0];
  for (int i = 0; i < N; ++i) q[1 + i] = x[i];
  return call(&F_TIP, (const double *[]){{q, coef}}, (double *[]){{tip}});"""
        length = """  double mo[3];
  if (call(&F_MOTION, (const double *[]){&t}, (double *[]){&mo[0], &mo[1], &mo[2]})) return 1;
  (void)x;
  *l = mo[0];
  return 0;"""
        rhs_name = "rhs_prescribed"
    else:
        state = (
            "x = (l [m], xi [m] (N), U [m/s], xidot [m/s] (N)), 2N + 2 entries; the force F(t) [N] is "
            "the scene's motion.F"
        )
        rhs = f"""  double F;
  if (call(&F_MOTION, (const double *[]){{&t}}, (double *[]){{&F}})) return 1;
  if ({prefix}coef(x[0], coef, NULL)) return 2;
  return call(&F_RHS, (const double *[]){{x, &F, coef}}, (double *[]){{xdot, NULL, NULL}});"""
        tip = f"""  (void)t;
  if ({prefix}coef(x[0], coef, NULL)) return 2;
  return call(&F_TIP, (const double *[]){{x, coef}}, (double *[]){{tip}});"""
        length = """  (void)t;
  *l = x[0];
  return 0;"""
        rhs_name = "rhs_force"
    header = f"""/* The scene {_ident(P.scene.name)} (model {P.model.key}) as plain C: double arrays in and out, no
   CasADi types. Generated by `axbeam export`; do not edit. Units: SI (m, s, N, J).

   Sizes:
     {M}N      = {P.n}      number of modes
     {M}NX     = {len(x0)}      entries of the state x
     {M}N_OUT  = {n_out}      output intervals: outputs at t_k = k {M}T_END / {M}N_OUT, k = 0 .. N_OUT
     {M}T_END  = {t_end!r}      end time [s]

   State: {state}.

   int {prefix}scene_init(void)
       allocates the work arrays; call it before the others (again: no effect). Returns 0, or 1
       (out of memory; the others then keep returning 3).
   extern const double {prefix}scene_x0[{M}NX]
       the initial state x(0) of the scene's `initial` section, as axbeam computes it [x's units].
   extern const char {prefix}scene_name[]
       the scene's `name`, as C string data (bytes outside printable ASCII as octal escapes).
   int {prefix}scene_rhs(double t, const double *x, double *xdot)
       in  t [s]; x[{M}NX] (units above).  out xdot[{M}NX] = dx/dt (x's units per s).
   int {prefix}scene_tip(double t, const double *x, double *tip)
       in  t [s]; x[{M}NX].  out *tip [m], the tip deflection w(1, t).
   int {prefix}scene_length(double t, const double *x, double *l)
       in  t [s]; x[{M}NX].  out *l [m], the length outside the hub.
   Each returns 0 when done, else one of these codes:
     {M}OK         0  done
     {M}EFUNCTION  1  a generated function failed
     {M}ERANGE     2  l is outside the coefficient table's range [{M}L_MIN, {M}L_MAX] m (see
                      {prefix}table.h, which also declares {prefix}coef)
     {M}EINIT      3  {prefix}scene_init was not called, or failed
     {M}EARG       4  a NULL pointer, or t not finite
   Only t is checked for finiteness: x is the caller's. */
#ifndef {M}SCENE_H
#define {M}SCENE_H
#define {M}N {P.n}
#define {M}NX {len(x0)}
#define {M}N_OUT {n_out}
#define {M}T_END {t_end!r}
#define {M}OK 0
#define {M}EFUNCTION 1
#define {M}ERANGE 2
#define {M}EINIT 3
#define {M}EARG 4
#ifdef __cplusplus
extern "C" {{
#endif
int {prefix}scene_init(void);
extern const double {prefix}scene_x0[{M}NX];
extern const char {prefix}scene_name[];
int {prefix}scene_rhs(double t, const double *x, double *xdot);
int {prefix}scene_tip(double t, const double *x, double *tip);
int {prefix}scene_length(double t, const double *x, double *l);
#ifdef __cplusplus
}}
#endif
#endif
"""
    source = f"""/* The scene {_ident(P.scene.name)} (model {P.model.key}): see {prefix}scene.h. Generated by
   `axbeam export`; do not edit. Calls the model's CasADi C ({prefix}model.h), the coefficient
   table ({prefix}table.h) and the scene's motion ({prefix}motion.h). */
#include <math.h>
#include <stdlib.h>
#include "{prefix}model.h"
#include "{prefix}table.h"
#include "{prefix}motion.h"
#include "{prefix}scene.h"

#define N {M}N
#define NQ ({M}N + 1)
#define NCOEF {M}NCOEF

const double {prefix}scene_x0[{M}NX] = {{{x0s}}};
const char {prefix}scene_name[] = {_c_string(P.scene.name)};

typedef int (*casadi_fn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*casadi_work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef struct {{ casadi_fn f; casadi_work_fn work; casadi_int *iw; double *w; }} fun_t;

static fun_t F_RHS = {{{prefix}{rhs_name}, {prefix}{rhs_name}_work, NULL, NULL}};
static fun_t F_TIP = {{{prefix}tip, {prefix}tip_work, NULL, NULL}};
static fun_t F_MOTION = {{{prefix}motion, {prefix}motion_work, NULL, NULL}};
static double coef[NCOEF];
static int ready = 0;                    /* {prefix}scene_init succeeded */

static int prepare(fun_t *fn) {{
  casadi_int n_arg, n_res, n_iw, n_w;
  if (fn->iw != NULL && fn->w != NULL) return 0;
  if (fn->work(&n_arg, &n_res, &n_iw, &n_w) || n_iw < 0 || n_w < 0) return 1;
  if (fn->iw == NULL) fn->iw = malloc(sizeof(casadi_int) * (size_t)(n_iw + 1));
  if (fn->w == NULL) fn->w = malloc(sizeof(double) * (size_t)(n_w + 1));
  return fn->iw == NULL || fn->w == NULL;
}}

/* the preconditions of the three functions below: initialised, pointers given, t finite */
#define CHECK(p1, p2) do {{ if (!ready) return {M}EINIT; \\
    if ((p1) == NULL || (p2) == NULL || !isfinite(t)) return {M}EARG; }} while (0)

static int call(fun_t *fn, const double **arg, double **res) {{
  return fn->f(arg, res, fn->iw, fn->w, 0) != 0;
}}

int {prefix}scene_init(void) {{
  if (!ready) ready = !(prepare(&F_RHS) || prepare(&F_TIP) || prepare(&F_MOTION));
  return ready ? {M}OK : 1;
}}

int {prefix}scene_rhs(double t, const double *x, double *xdot) {{
  CHECK(x, xdot);
{rhs}
}}

int {prefix}scene_tip(double t, const double *x, double *tip) {{
  CHECK(x, tip);
{tip}
}}

int {prefix}scene_length(double t, const double *x, double *l) {{
  CHECK(x, l);
{length}
}}
"""
    program = f"""/* Fixed-step RK4 integration of scene {_ident(P.scene.name)} (model {P.model.key}), no Python needed.
   Generated by `axbeam export`; do not edit.

   Usage:  ./simulate [SUBSTEPS]   prints CSV: the header line "t,tip", then one row per output time
                                   t_k = k t_end / {n_out}, t_end = {t_end!r} s (t [s], tip deflection [m]),
                                   with SUBSTEPS RK4 steps per output interval (default {substeps};
                                   1 <= SUBSTEPS <= {MAX_SUBSTEPS})
           ./simulate --coef L     prints coef and dcoef/dl at length L [m] ({prefix}coef)
   Exit status: 0 done; 1 a generated function failed, l left the table, or the state stopped
   being finite or the tip deflection exceeded l0 (too few SUBSTEPS: the message says where);
   2 a bad argument (with the usage line); 3 writing the output failed (a full disk, a closed
   stdout). Every failure prints its message on stderr. Only the plain-C API of {prefix}scene.h
   and {prefix}table.h is used. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "{prefix}scene.h"
#include "{prefix}table.h"

#define NX {M}NX
static const long SUBSTEPS = {substeps};
#define MAX_SUBSTEPS {MAX_SUBSTEPS}L
static const double L0 = {_num(P.scene.beam.l0)};        /* m, the beam's length */

static int usage(const char *prog, const char *why) {{
  fprintf(stderr, "simulate: %s\\nusage: %s [SUBSTEPS] | --coef L   (1 <= SUBSTEPS <= %ld, default %ld)\\n",
          why, prog, MAX_SUBSTEPS, SUBSTEPS);
  return 2;
}}

static int write_failed(int err) {{
  fprintf(stderr, "simulate: writing the output failed: %s\\n", err ? strerror(err) : "write error");
  return 3;
}}

/* the output's end: a buffered write error (a full disk, a closed stdout) is exit status 3 */
static int finish(void) {{
  errno = 0;
  const int bad = ferror(stdout) || fflush(stdout) != 0;
  const int err = errno;
  if (fclose(stdout) != 0 || bad) return write_failed(err ? err : errno);
  return 0;
}}

static int rhs(double t, const double *x, double *dx) {{
  const int status = {prefix}scene_rhs(t, x, dx);
  if (status == 2) {{
    double l = 0.0;
    {prefix}scene_length(t, x, &l);
    fprintf(stderr, "simulate: l = %.17g m at t = %.17g s is outside the table\\n", l, t);
  }}
  return status;
}}

static int rk4(double t, double h, double *x) {{
  double k1[NX], k2[NX], k3[NX], k4[NX], y[NX];
  if (rhs(t, x, k1)) return 1;
  for (int i = 0; i < NX; ++i) y[i] = x[i] + 0.5 * h * k1[i];
  if (rhs(t + 0.5 * h, y, k2)) return 1;
  for (int i = 0; i < NX; ++i) y[i] = x[i] + 0.5 * h * k2[i];
  if (rhs(t + 0.5 * h, y, k3)) return 1;
  for (int i = 0; i < NX; ++i) y[i] = x[i] + h * k3[i];
  if (rhs(t + h, y, k4)) return 1;
  for (int i = 0; i < NX; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  for (int i = 0; i < NX; ++i)
    if (!isfinite(x[i])) {{
      fprintf(stderr, "simulate: the state x[%d] is not finite at t = %.17g s (RK4 step %.3g s): "
              "too few SUBSTEPS? try a larger number\\n", i, t + h, h);
      return 1;
    }}
  return 0;
}}

int main(int argc, char **argv) {{
  const char *prog = argc > 0 ? argv[0] : "simulate";
  if ({prefix}scene_init()) {{ fprintf(stderr, "simulate: out of memory\\n"); return 1; }}
  if (argc >= 2 && strcmp(argv[1], "--coef") == 0) {{
    static double coef[{M}NCOEF], dcoef[{M}NCOEF];
    char *end;
    if (argc != 3) return usage(prog, "--coef needs one length L [m]");
    errno = 0;
    double l = strtod(argv[2], &end);
    if (end == argv[2] || *end != '\\0' || errno == ERANGE || {prefix}coef(l, coef, dcoef)) {{
      fprintf(stderr, "simulate: --coef needs a length in [%.17g, %.17g] m\\n", {M}L_MIN, {M}L_MAX);
      return 2;
    }}
    for (int i = 0; i < {M}NCOEF; ++i)
      if (printf("%.17e %.17e\\n", coef[i], dcoef[i]) < 0) return write_failed(errno);
    return finish();
  }}
  long substeps = SUBSTEPS;
  if (argc == 2) {{
    char *end;
    errno = 0;
    substeps = strtol(argv[1], &end, 10);
    if (argv[1][0] < '0' || argv[1][0] > '9' || *end != '\\0' || errno == ERANGE
        || substeps < 1 || substeps > MAX_SUBSTEPS)
      return usage(prog, "SUBSTEPS must be a whole number from 1 to the limit below");
  }} else if (argc > 2) {{
    return usage(prog, "too many arguments");
  }}
  double x[NX], tip;
  memcpy(x, {prefix}scene_x0, sizeof x);
  if (printf("t,tip\\n") < 0) return write_failed(errno);
  for (long k = 0; k <= {M}N_OUT; ++k) {{
    const double t = {M}T_END * (double)k / {M}N_OUT;
    const int status = {prefix}scene_tip(t, x, &tip);
    if (status) {{
      fprintf(stderr, "simulate: the tip at t = %.17g s failed (%s)\\n", t,
              status == {M}ERANGE ? "l is outside the table" : "a generated function failed");
      return 1;
    }}
    if (!isfinite(tip) || fabs(tip) > L0) {{        /* a clamped beam cannot deflect by more than its length */
      fprintf(stderr, "simulate: the tip deflection %.6g m at t = %.17g s is %s: the RK4 steps are unstable, "
              "too few SUBSTEPS (%ld)? try a larger number\\n", tip, t,
              isfinite(tip) ? "larger than the beam's length l0" : "not finite", substeps);
      return 1;
    }}
    if (printf("%.17g,%.17g\\n", t, tip) < 0 || ferror(stdout)) return write_failed(errno);
    if (k == {M}N_OUT) break;
    const double h = ({M}T_END * (double)(k + 1) / {M}N_OUT - t) / (double)substeps;
    for (long j = 0; j < substeps; ++j)
      if (rk4(t + (double)j * h, h, x)) return 1;
  }}
  return finish();
}}
"""
    return header, source, program


def _makefile(prefix: str) -> str:
    lib = f"lib{prefix}scene.a"
    objs = f"{prefix}scene.o {prefix}table.o {prefix}motion.o {prefix}model.o"
    return f"""# Build the scene's simulation in C (axbeam export; do not edit). No Python needed.
# Default target: ./simulate. {lib}: the scene as a static library (API in {prefix}scene.h).
CC ?= cc
AR ?= ar
CFLAGS = -Wall -Wextra -O2
all: simulate
simulate: simulate.o {lib}
\t$(CC) $(CFLAGS) -o $@ simulate.o {lib} -lm
{lib}: {objs}
\t$(AR) rcs $@ {objs}
simulate.o: simulate.c {prefix}scene.h {prefix}table.h
{prefix}scene.o: {prefix}scene.c {prefix}scene.h {prefix}model.h {prefix}table.h {prefix}motion.h
{prefix}table.o: {prefix}table.c {prefix}table.h
{prefix}motion.o: {prefix}motion.c {prefix}motion.h
{prefix}model.o: {prefix}model.c {prefix}model.h
# CasADi's generated signatures carry (iw, w, mem) whether or not a function uses them: only
# that warning is off for the two CasADi files; every file of ours builds warning-free.
{prefix}motion.o {prefix}model.o: CFLAGS += -Wno-unused-parameter
%.o: %.c
\t$(CC) $(CFLAGS) -c $< -o $@
clean:
\trm -f simulate {lib} *.o
.PHONY: all clean
"""


def export_c(scene, out, substeps: int | None = None, log=None) -> Path:
    """Write the scene's C program into `out` (new or empty folder); returns the folder."""
    from axbeam.runtime.integrate.simulate import Problem

    out = Path(out)
    _refuse_out(out)
    P = Problem(scene, log=log)
    prefix, model = P.model.prefix, P.model
    out.mkdir(parents=True, exist_ok=True)
    for name in (prefix + "model.c", prefix + "model.h"):
        shutil.copyfile(model.folder / name, out / name)
    h, c = _table_files(prefix, P)
    (out / f"{prefix}table.h").write_text(h)
    (out / f"{prefix}table.c").write_text(c)
    gen = ca.CodeGenerator(f"{prefix}motion.c", {"with_header": True})
    gen.add(_motion_function(prefix, P.scene))
    gen.generate(str(out) + "/")
    header, source, program = _scene_files(prefix, P, substeps or _default_substeps(P))
    (out / f"{prefix}scene.h").write_text(header)
    (out / f"{prefix}scene.c").write_text(source)
    (out / "simulate.c").write_text(program)
    (out / "Makefile").write_text(_makefile(prefix))
    return out


def scene_prefix(out: Path) -> str:
    """The symbol prefix (axb_<hash>_) of an exported folder, from its scene header's name."""
    return next(Path(out).glob("*scene.h")).name[: -len("scene.h")]


def export_c_cli(args) -> int:
    """`axbeam export-c SCENE [--set K=V ...] --out DIR`."""
    from axbeam.scene import load_scene
    from axbeam.runtime.outputs.files import staging

    _refuse_out(Path(args.out))  # before any work
    scene = load_scene(args.scene, args.set)
    out = Path(args.out)
    with staging(out) as tmp:  # all or nothing
        export_c(scene, tmp)
        _refuse_out(out)  # still new or empty
    print(
        f"wrote {out}: `make -C {out}` builds ./simulate (CSV t,tip at the scene's output times) and "
        f"lib{scene_prefix(out)}scene.a"
    )
    return 0
