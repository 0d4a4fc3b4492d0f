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


def check_export_out(out: Path) -> None:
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


LOAD_ROWS = 14  # rows of runtime/outputs/loads.py load_vectors (the shape integrals of the root loads)


def load_vector_table(P):
    """The root loads' shape integrals (loads.load_vectors, LOAD_ROWS x n, column-major) over the
    run's lengths as a Chebyshev table in s = ln l (a constant over [ln a, ln a + 1] at a fixed
    length, as CoefficientTable does); the tolerance of loads.shape_vectors' own table."""
    from axbeam.modes.table import ChebTable
    from axbeam.runtime.outputs.loads import load_vectors

    a, b = P.table.l_range
    f = lambda ss: np.array([load_vectors(P, np.exp(s)).ravel(order="F") for s in np.atleast_1d(ss)])
    if b - a < 1e-9 * b:
        return ChebTable(np.log(a), np.log(a) + 1.0, f([np.log(a)]).T)
    return ChebTable.fit(f, np.log(a), np.log(b), tol=1e-10, atol=1e-12)


def _series(name: str, C: np.ndarray, s_a: float, s_b: float) -> str:
    body = ",\n".join("  {" + ", ".join(_num(v) for v in row) + "}" for row in C)
    return (
        f"static const double {name}_S[2] = {{{_num(s_a)}, {_num(s_b)}}};   /* ln l range of x */\n"
        f"static const double {name}[{C.shape[0]}][{C.shape[1]}] = {{\n{body}\n}};\n"
    )


def _table_files(prefix: str, P, V) -> tuple[str, str]:
    M = prefix.upper()
    tab = P.table
    C = np.asarray(tab.table.coefficients, float)
    rows, deg1 = C.shape
    CV = np.asarray(V.coefficients, float)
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
   int {prefix}load_vectors(double l, double *v)
     out  v      the {M}NLOADV = {CV.shape[0]} shape integrals of the root loads at l ({LOAD_ROWS} x N,
                 column-major; rows as runtime/outputs/loads.py shape_vectors), same range and codes.
   The tables: Chebyshev series of degree {deg1 - 1} (load vectors: {CV.shape[1] - 1}) in
   x = (2 s - S_A - S_B)/(S_B - S_A), s = ln l, evaluated by Clenshaw's recurrence (and its
   derivative). The beam's numbers (rho_A, EI, l0, M_L, J_L, g, kv, alpha) are inside the table's values. */
#ifndef {M}TABLE_H
#define {M}TABLE_H
#define {M}TABLE_DEGREE {deg1 - 1}
#ifndef {M}NCOEF
#define {M}NCOEF {rows}      /* entries of coef (as in {prefix}model.h) */
#endif
#define {M}NLOADV {CV.shape[0]}
#define {M}L_MIN {lo!r}      /* m */
#define {M}L_MAX {hi!r}      /* m */
#ifdef __cplusplus
extern "C" {{
#endif
int {prefix}coef(double l, double *coef, double *dcoef);
int {prefix}load_vectors(double l, double *v);
#ifdef __cplusplus
}}
#endif
#endif
"""
    c = f"""/* Coefficient table of scene {_ident(P.scene.name)} for model {P.model.key} (axbeam export-c; do not edit).
   See {prefix}table.h. */
#include <math.h>
#include <stddef.h>
#include "{prefix}table.h"

static const double L_LO = {lo!r}, L_HI = {hi!r}, SLACK = {slack!r};
{_series("TABLE", C, tab.table.a, tab.table.b)}
{_series("LOADV", CV, V.a, V.b)}
/* out[i] = sum_k T[i][k] T_k(x) and its d/dl (dout may be NULL) for rows i < rows */
static void clenshaw(int rows, int nc, const double *T, const double *S, double l, double *out, double *dout) {{
  const double x = (2.0 * log(l) - S[0] - S[1]) / (S[1] - S[0]);
  const double dx_dl = 2.0 / ((S[1] - S[0]) * l);
  for (int i = 0; i < rows; ++i) {{
    const double *c = T + (size_t)i * (size_t)nc;
    double b1 = 0.0, b2 = 0.0, d1 = 0.0, d2 = 0.0;                   /* b_(k+1), b_(k+2), b' */
    for (int k = nc - 1; k >= 1; --k) {{
      const double b = c[k] + 2.0 * x * b1 - b2;
      const double d = 2.0 * b1 + 2.0 * x * d1 - d2;
      b2 = b1; b1 = b; d2 = d1; d1 = d;
    }}
    out[i] = c[0] + x * b1 - b2;
    if (dout != NULL) dout[i] = (b1 + x * d1 - d2) * dx_dl;
  }}
}}

static int outside(double l) {{ return !(l >= L_LO - SLACK && l <= L_HI + SLACK); }}   /* also NaN */

int {prefix}coef(double l, double *coef, double *dcoef) {{
  if (coef == NULL || outside(l)) return 1;
  clenshaw({rows}, {deg1}, &TABLE[0][0], TABLE_S, l, coef, dcoef);
  return 0;
}}

int {prefix}load_vectors(double l, double *v) {{
  if (v == NULL || outside(l)) return 1;
  clenshaw({CV.shape[0]}, {CV.shape[1]}, &LOADV[0][0], LOADV_S, l, v, NULL);
  return 0;
}}
"""
    return h, c


def _outputs_function(prefix: str, P) -> ca.Function:
    """The output columns (OUTPUT_NAMES) at one state as a CasADi Function for code generation:
    prescribed (mo = [l, U, dU/dt], x, coef, v), force-driven (F, x, coef, v); v the load vectors.
    The same model functions and momentum balance as the Python run's columns."""
    from axbeam.runtime.outputs.loads import momentum_balance

    n, m = P.n, P.model
    coef = ca.MX.sym("coef", m.n_coef)
    V = ca.MX.sym("v", LOAD_ROWS, n)
    if P.prescribed:
        first = ca.MX.sym("mo", 3)
        x = ca.MX.sym("x", 2 * n + 2)
        l, U, Udot, xi, xid = first[0], first[1], first[2], x[:n], x[n : 2 * n]
        ode, F, _, _ = m["rhs_prescribed"](U, Udot, xi, xid, coef)
        xidd = ode[n : 2 * n]
    else:
        first = F = ca.MX.sym("F")
        x = ca.MX.sym("x", 2 * n + 4)
        l, xi, U, xid = x[0], x[1 : n + 1], x[n + 1], x[n + 2 : 2 * n + 2]
        ode = m["rhs_force"](x[: 2 * n + 2], F, coef)[0]
        Udot, xidd = ode[n + 1], ode[n + 2 : 2 * n + 2]
    q, qd = ca.vertcat(l, xi), ca.vertcat(U, xid)
    tip = m["tip"](q, coef)
    E = m["energy"](q, qd, coef)[0]
    Mr, Qr = momentum_balance(P.scene, lambda row, v: ca.mtimes(V[row, :], v), l, U, Udot, xi, xid, xidd)
    cols = [l, U, F, tip, E, x[x.numel() - 2], x[x.numel() - 1], Mr, Qr]
    beam = P.scene.beam
    if beam.c is not None:
        cols.append(-Mr * beam.c / beam.I)
    f = ca.Function(prefix + "outputs", [first, x, coef, V], [ca.vertcat(*cols)], ["in", "x", "coef", "v"], ["y"])
    return f  # MX: the model functions solve M qdd = f by a factorisation (no SX expansion)


def output_names(scene) -> list[str]:
    """The columns of `simulate` and of <prefix>scene_outputs, in order (names of trajectory.csv)."""
    return ["l", "U", "F", "tip", "E", "W", "D", "M_root", "Q_root"] + (
        ["sigma_root"] if scene.beam.c is not None else []
    )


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


def _scene_files(prefix: str, P) -> tuple[str, str]:
    """(<prefix>scene.h, <prefix>scene.c): the scene's plain-C public API (double arrays only, no
    CasADi types): initial state, right-hand side, its Jacobian, the output columns."""
    M = prefix.upper()
    pre = P.prescribed
    x0 = P.initial_state()  # with the W, D accumulators (zero)
    n_out = len(P.t_out) - 1
    t_end = float(P.t_out[-1])
    x0s = ", ".join(_num(v) for v in x0)
    names = output_names(P.scene)
    from axbeam.runtime.outputs.files import units

    unit = units(names)
    col_doc = "\n".join(f"         y[{i:2d}] {nm:<10} [{unit[nm]}]" for i, nm in enumerate(names))
    if pre:
        state = (
            "x = (xi [m] (N), xidot [m/s] (N), W [J], D [J]), 2N + 2 entries; the length follows the scene's "
            "motion.l: l(t) [m], U(t) [m/s], dU/dt(t) [m/s^2]"
        )
        drive = f"""  if (call(&F_MOTION, (const double *[]){{&t}}, (double *[]){{&mo[0], &mo[1], &mo[2]}})) return 1;
  if ({prefix}coef(mo[0], coef, {{dcoef}})) return 2;"""
        rhs = (
            drive.replace("{dcoef}", "NULL")
            + """
  return call(&F_RHS, (const double *[]){&mo[1], &mo[2], x, x + N, coef},
              (double *[]){xdot, NULL, xdot + 2 * N, xdot + 2 * N + 1});"""
        )
        jac = (
            drive.replace("{dcoef}", "NULL")
            + """
  return call(&F_JAC, (const double *[]){&mo[1], &mo[2], x, x + N, coef}, (double *[]){jd});"""
        )
        outs = (
            drive.replace("{dcoef}", "NULL")
            + f"""
  if ({prefix}load_vectors(mo[0], loadv)) return 2;
  return call(&F_OUT, (const double *[]){{mo, x, coef, loadv}}, (double *[]){{y}});"""
        )
        tip = (
            drive.replace("{dcoef}", "NULL")
            + """
  q[0] = mo[0];
  for (int i = 0; i < N; ++i) q[1 + i] = x[i];
  return call(&F_TIP, (const double *[]){q, coef}, (double *[]){tip});"""
        )
        length = """  if (call(&F_MOTION, (const double *[]){&t}, (double *[]){&mo[0], &mo[1], &mo[2]})) return 1;
  *l = mo[0];
  return 0;"""
        rhs_name, locals_ = "rhs_prescribed", "double mo[3], q[NQ]; (void)q;"
    else:
        state = (
            "x = (l [m], xi [m] (N), U [m/s], xidot [m/s] (N), W [J], D [J]), 2N + 4 entries; the force "
            "F(t) [N] is the scene's motion.F"
        )
        drive = f"""  if (force_in != NULL) mo[0] = *force_in;
  else if (call(&F_MOTION, (const double *[]){{&t}}, (double *[]){{&mo[0]}})) return 1;
  if ({prefix}coef(x[0], coef, {{dcoef}})) return 2;"""
        rhs = (
            drive.replace("{dcoef}", "NULL")
            + """
  return call(&F_RHS, (const double *[]){x, &mo[0], coef}, (double *[]){xdot, xdot + 2 * N + 2, xdot + 2 * N + 3});"""
        )
        jac = (
            drive.replace("{dcoef}", "dcoef")
            + """
  return call(&F_JAC, (const double *[]){x, &mo[0], coef, dcoef}, (double *[]){jd});"""
        )
        outs = (
            drive.replace("{dcoef}", "NULL")
            + f"""
  if ({prefix}load_vectors(x[0], loadv)) return 2;
  return call(&F_OUT, (const double *[]){{mo, x, coef, loadv}}, (double *[]){{y}});"""
        )
        tip = f"""  (void)mo;
  if ({prefix}coef(x[0], coef, NULL)) return 2;
  return call(&F_TIP, (const double *[]){{x, coef}}, (double *[]){{tip}});"""
        length = """  (void)mo;
  *l = x[0];
  return 0;"""
        rhs_name, locals_ = "rhs_force", "double mo[1];"
    jac_name = "jac_" + rhs_name
    jac_rows, jac_cols = P.model[jac_name].size_out(0)
    ny = len(names)
    header = f"""/* The scene {_ident(P.scene.name)} (model {P.model.key}) as plain C: double arrays in and out, no
   CasADi types. Generated by `axbeam export`; do not edit. Units: SI (m, s, N, J, Pa).

   Sizes:
     {M}N      = {P.n}      number of modes
     {M}NX     = {len(x0)}      entries of the state x
     {M}NY     = {ny}      output columns y
     {M}N_OUT  = {n_out}      output intervals: outputs at t_k = k {M}T_END / {M}N_OUT, k = 0 .. N_OUT
     {M}T_END  = {t_end!r}      end time [s]

   State: {state}. W = int F U dt and D = int 2 (dissipation) dt accumulate from 0.

   int {prefix}scene_init(void)
       allocates the work arrays; call it before the others (again: no effect). Returns 0, or 1
       (out of memory; the others then keep returning 3).
   extern const double {prefix}scene_x0[{M}NX]
       the initial state x(0) of the scene's `initial` section, as axbeam computes it [x's units].
   extern const double {prefix}scene_rtol, {prefix}scene_atol; extern const long {prefix}scene_max_steps
       the scene's solver.rtol, solver.atol [x's units] and solver.max_steps.
   extern const char {prefix}scene_name[]
       the scene's `name`, as C string data (bytes outside printable ASCII as octal escapes).
   extern const char *const {prefix}scene_output_names[{M}NY], *const {prefix}scene_output_units[{M}NY]
       the output columns' names (those of axbeam's trajectory.csv) and units.
   int {prefix}scene_rhs(double t, const double *x, double *xdot)
       in  t [s]; x[{M}NX] (units above).  out xdot[{M}NX] = dx/dt (x's units per s).
   int {prefix}scene_jac(double t, const double *x, double *jac)
       in  t [s]; x[{M}NX].  out jac[{M}NX * {M}NX] = d xdot / dx, column-major:
       jac[i + j * {M}NX] = d xdot_i / d x_j (the model's generated Jacobian; columns of W, D are zero).
   int {prefix}scene_outputs(double t, const double *x, double *y)
       in  t [s]; x[{M}NX].  out y[{M}NY], the columns (as axbeam's trajectory.csv computes them):
{col_doc}
       M_root, Q_root by the momentum balance (docs/model.md "Root loads").
   int {prefix}scene_tip(double t, const double *x, double *tip)
       in  t [s]; x[{M}NX].  out *tip [m], the tip deflection w(1, t).
   int {prefix}scene_length(double t, const double *x, double *l)
       in  t [s]; x[{M}NX].  out *l [m], the length outside the hub.
{
        ""
        if pre
        else f'''   void {prefix}scene_set_force(const double *F)
       F [N]: the axial force the functions above use instead of the scene's motion.F (read at each
       call, so the caller may change *F between calls; the memory stays the caller's); NULL: motion.F.
'''
    }   Each returns 0 when done, else one of these codes:
     {M}OK         0  done
     {M}EFUNCTION  1  a generated function failed
     {M}ERANGE     2  l is outside the coefficient table's range [{M}L_MIN, {M}L_MAX] m (see
                      {prefix}table.h, which also declares {prefix}coef)
     {M}EINIT      3  {prefix}scene_init was not called, or failed
     {M}EARG       4  a NULL pointer, or t not finite
   Only t is checked for finiteness: x is the caller's. The integrators are in {prefix}solver.h. */
#ifndef {M}SCENE_H
#define {M}SCENE_H
#define {M}N {P.n}
#define {M}NX {len(x0)}
#define {M}NY {ny}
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
extern const double {prefix}scene_rtol, {prefix}scene_atol;
extern const long {prefix}scene_max_steps;
extern const char {prefix}scene_name[];
extern const char *const {prefix}scene_output_names[{M}NY];
extern const char *const {prefix}scene_output_units[{M}NY];
int {prefix}scene_rhs(double t, const double *x, double *xdot);
int {prefix}scene_jac(double t, const double *x, double *jac);
int {prefix}scene_outputs(double t, const double *x, double *y);
int {prefix}scene_tip(double t, const double *x, double *tip);
int {prefix}scene_length(double t, const double *x, double *l);{
        ""
        if pre
        else f'''
void {prefix}scene_set_force(const double *F);'''
    }
#ifdef __cplusplus
}}
#endif
#endif
"""
    quoted = lambda xs: ", ".join(_c_string(v) for v in xs)
    source = f"""/* The scene {_ident(P.scene.name)} (model {P.model.key}): see {prefix}scene.h. Generated by
   `axbeam export`; do not edit. Calls the model's CasADi C ({prefix}model.h), the coefficient
   table ({prefix}table.h), the scene's motion ({prefix}motion.h) and outputs ({prefix}outputs.h). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "{prefix}model.h"
#include "{prefix}table.h"
#include "{prefix}motion.h"
#include "{prefix}outputs.h"
#include "{prefix}scene.h"

#define N {M}N
#define NX {M}NX
#define NQ ({M}N + 1)
#define NCOEF {M}NCOEF
#define JAC_ROWS {jac_rows}
#define JAC_COLS {jac_cols}

const double {prefix}scene_x0[{M}NX] = {{{x0s}}};
const double {prefix}scene_rtol = {_num(P.scene.solver.rtol)}, {prefix}scene_atol = {_num(P.scene.solver.atol)};
const long {prefix}scene_max_steps = {int(P.scene.solver.max_steps)};
const char {prefix}scene_name[] = {_c_string(P.scene.name)};
const char *const {prefix}scene_output_names[{M}NY] = {{{quoted(names)}}};
const char *const {prefix}scene_output_units[{M}NY] = {{{quoted(unit[nm] for nm in names)}}};

typedef int (*casadi_fn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*casadi_work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef const casadi_int *(*casadi_sp_fn)(casadi_int);
typedef struct {{
  casadi_fn f; casadi_work_fn work; casadi_sp_fn sp_out; casadi_int n_in, n_out;
  const casadi_real **arg; casadi_real **res; casadi_int *iw; double *w; double *nz;
}} fun_t;
#define FUN(name, n_in, n_out) {{{prefix}##name, {prefix}##name##_work, {prefix}##name##_sparsity_out, n_in, n_out, \\
                                NULL, NULL, NULL, NULL, NULL}}

static fun_t F_RHS = FUN({rhs_name}, {5 if pre else 3}, {4 if pre else 3});
static fun_t F_JAC = FUN({jac_name}, {5 if pre else 4}, 1);
static fun_t F_TIP = FUN(tip, 2, 1);
static fun_t F_MOTION = FUN(motion, 1, {3 if pre else 1});
static fun_t F_OUT = FUN(outputs, 4, 1);
static double coef[NCOEF], loadv[{M}NLOADV];{'' if pre else ' static double dcoef[NCOEF];'}
static double jd[JAC_ROWS * JAC_COLS];   /* the model's Jacobian (dense, column-major) */
static int ready = 0;                    /* {prefix}scene_init succeeded */

/* CasADi's compressed sparsity: nrow, ncol, then 1 (dense) or colind[ncol + 1] (from 0), row[nnz] */
static casadi_int nonzeros(const casadi_int *sp) {{ return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]]; }}

static int prepare(fun_t *fn) {{
  casadi_int n_arg, n_res, n_iw, n_w;
  if (fn->iw != NULL) return 0;
  if (fn->work(&n_arg, &n_res, &n_iw, &n_w) || n_iw < 0 || n_w < 0 || n_arg < fn->n_in || n_res < fn->n_out) return 1;
  fn->arg = calloc((size_t)n_arg + 1, sizeof *fn->arg);
  fn->res = calloc((size_t)n_res + 1, sizeof *fn->res);
  fn->w = malloc(sizeof(double) * (size_t)(n_w + 1));
  fn->iw = malloc(sizeof(casadi_int) * (size_t)(n_iw + 1));
  casadi_int nnz = 0;
  for (casadi_int i = 0; i < fn->n_out; ++i) nnz += nonzeros(fn->sp_out(i));
  fn->nz = malloc(sizeof(double) * (size_t)(nnz + 1));
  return fn->arg == NULL || fn->res == NULL || fn->w == NULL || fn->iw == NULL || fn->nz == NULL;
}}

/* the preconditions of the functions below: initialised, pointers given, t finite */
#define CHECK(p1, p2) do {{ if (!ready) return {M}EINIT; \\
    if ((p1) == NULL || (p2) == NULL || !isfinite(t)) return {M}EARG; }} while (0)

/* CasADi's calling convention: argument and result pointer arrays of the function's own work size;
   a result holds only its structural nonzeros (a structurally zero dU/dt of a uniform motion, the
   dissipation of an undamped beam are written nowhere): each is written dense, zeros included */
static int call(fun_t *fn, const double **arg, double **res) {{
  double *p = fn->nz;
  for (casadi_int i = 0; i < fn->n_in; ++i) fn->arg[i] = arg[i];
  for (casadi_int i = 0; i < fn->n_out; ++i) {{
    const casadi_int *sp = fn->sp_out(i);
    fn->res[i] = sp[2] == 1 ? res[i] : res[i] != NULL ? p : NULL;   /* dense: in place */
    p += nonzeros(sp);
  }}
  if (fn->f(fn->arg, fn->res, fn->iw, fn->w, 0) != 0) return 1;
  p = fn->nz;
  for (casadi_int i = 0; i < fn->n_out; ++i) {{
    const casadi_int *sp = fn->sp_out(i), nrow = sp[0], ncol = sp[1], *colind = sp + 2, *row = sp + 3 + ncol;
    if (sp[2] == 1) continue;
    if (res[i] != NULL) {{
      memset(res[i], 0, sizeof(double) * (size_t)(nrow * ncol));
      for (casadi_int j = 0; j < ncol; ++j)
        for (casadi_int k = colind[j]; k < colind[j + 1]; ++k) res[i][row[k] + j * nrow] = p[k];
    }}
    p += colind[ncol];
  }}
  return 0;
}}

{
        ""
        if pre
        else f'''static const double *force_in = NULL;   /* {prefix}scene_set_force's F, or NULL: motion.F */
void {prefix}scene_set_force(const double *F) {{ force_in = F; }}
'''
    }
int {prefix}scene_init(void) {{
  if (!ready) {{
    ready = !(prepare(&F_RHS) || prepare(&F_JAC) || prepare(&F_TIP) || prepare(&F_MOTION) || prepare(&F_OUT));
  }}
  return ready ? {M}OK : 1;
}}

int {prefix}scene_rhs(double t, const double *x, double *xdot) {{
  {locals_}
  CHECK(x, xdot);
{rhs}
}}

static int jac_nonzeros(double t, const double *x) {{
  {locals_}
{jac}
}}

int {prefix}scene_jac(double t, const double *x, double *jac) {{
  CHECK(x, jac);
  const int status = jac_nonzeros(t, x);
  if (status) return status;
  memset(jac, 0, sizeof(double) * NX * NX);
  for (int j = 0; j < JAC_COLS; ++j)
    for (int i = 0; i < JAC_ROWS; ++i) jac[i + j * NX] = jd[i + j * JAC_ROWS];
  return 0;
}}

int {prefix}scene_outputs(double t, const double *x, double *y) {{
  {locals_}
  CHECK(x, y);
{outs}
}}

int {prefix}scene_tip(double t, const double *x, double *tip) {{
  {locals_}
  CHECK(x, tip);
{tip}
}}

int {prefix}scene_length(double t, const double *x, double *l) {{
  {locals_}
  CHECK(x, l);
{length}
}}
"""
    return header, source


def radau_constants() -> dict:
    """The 3-stage Radau IIA method (order 5, stage order 3, L-stable) as scipy.integrate.Radau
    runs it (Hairer & Wanner, Solving ODEs II, section IV.8): nodes C, the error estimate's E, the
    eigenvalues of A^-1 (one real, one complex pair), its eigenvector basis T (A^-1 = T L T^-1),
    and P, the collocation polynomial's coefficients (dense output y_old + Z^T P [s, s^2, s^3])."""
    s6 = 6**0.5
    T = np.array(
        [
            [0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
            [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
            [1.0, 1.0, 0.0],
        ]
    )
    return {
        "C": np.array([(4 - s6) / 10, (4 + s6) / 10, 1.0]),
        "E": np.array([-13 - 7 * s6, -13 + 7 * s6, -1.0]) / 3,
        "MU_REAL": 3 + 3 ** (2 / 3) - 3 ** (1 / 3),
        "MU_COMPLEX": complex(3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3)), -0.5 * (3 ** (5 / 6) + 3 ** (7 / 6))),
        "T": T,
        "TI": np.linalg.inv(T),
        "P": np.array(
            [
                [13 / 3 + 7 * s6 / 3, -23 / 3 - 22 * s6 / 3, 10 / 3 + 5 * s6],
                [13 / 3 - 7 * s6 / 3, -23 / 3 + 22 * s6 / 3, 10 / 3 - 5 * s6],
                [1 / 3, -8 / 3, 10 / 3],
            ]
        ),
    }


def _solver_files(prefix: str, P) -> tuple[str, str]:
    """(<prefix>solver.h, <prefix>solver.c): Radau IIA with error control and dense output (the
    default; scipy.integrate.Radau's algorithm) and fixed-step RK4 over the scene's right-hand
    side, C99 and libm only.

    Radau IIA (stage order 3) rather than a Rosenbrock method: no order reduction on the
    overdamped, l-dependent top modes, and the Python runtime runs the same algorithm
    (solver.method = "radau"), so step counts compare one to one (steel-tube.toml at rtol 1e-8:
    546 steps here, 543 in scipy)."""
    M = prefix.upper()
    R = radau_constants()
    arr = lambda v: ", ".join(_num(x) for x in np.ravel(v))
    rows = lambda m: ", ".join("{" + arr(r) + "}" for r in m)
    header = f"""/* Integrators of scene {_ident(P.scene.name)} (model {P.model.key}) over {prefix}scene.h. Generated
   by `axbeam export`; do not edit. C99 and libm only; not re-entrant (static work arrays: one
   integration at a time in a process).

   int {prefix}radau_init({prefix}radau *r, double t0, const double *x0, double t_bound,
                          double rtol, double atol, long max_steps)
       starts an integration at t0 [s] from x0[{M}NX] that may step up to t_bound [s] (> t0) by the
       3-stage Radau IIA method (order 5, L-stable, stiff-safe; the model's generated Jacobian;
       scipy.integrate.Radau's algorithm: simplified Newton, error estimate and step control of
       Hairer & Wanner's RADAU5), steps chosen so that each step's error estimate e has
       sqrt(mean((e_i / (atol + rtol max(|x_i|, |x_new_i|)))^2)) <= 1; 1e-14 <= rtol <= 1 [-],
       atol > 0 [x's units]; at most max_steps steps between two calls of radau_to.
   int {prefix}radau_to({prefix}radau *r, double t, double *x)
       steps on until t (t0 <= t <= t_bound, not before an earlier call's t) and writes x(t) [x's
       units] from the last step's collocation polynomial (order 3 between the steps' ends).
   int {prefix}rk4(double t0, double t1, double *x, long substeps, {prefix}stats *st)
       x(t0) -> x(t1) by `substeps` classical RK4 steps of equal size (no error control: an explicit
       method, unstable on a stiff scene when h times the top rate exceeds about 2.8).
   Each returns 0, a code of {prefix}scene.h (1 .. 4) from the right-hand side, or
     {M}ESTEPS     5  max_steps steps did not reach t
     {M}ESTEP      6  the step size fell to rounding of t, or the state stopped being finite
     {M}EBADARG    7  t outside [t0, t_bound] or before the last call's, a tolerance or count out
                      of range, a NULL pointer; and radau_to after a failure */
#ifndef {M}SOLVER_H
#define {M}SOLVER_H
#define {M}ESTEPS 5
#define {M}ESTEP 6
#define {M}EBADARG 7
#ifdef __cplusplus
extern "C" {{
#endif
typedef struct {{
  long steps;      /* accepted steps */
  long rejected;   /* rejected steps (error too large, or Newton's iteration failed to converge) */
  long fevals;     /* right-hand side evaluations */
  long jevals;     /* Jacobian evaluations */
  long lus;        /* LU factorisations */
  double h;        /* the last step size [s] */
  double t_fail;   /* where a failure happened [s] */
}} {prefix}stats;
typedef struct {{                       /* the integrator's state between calls (read st only) */
  {prefix}stats st;
  double t, t_old, t_bound, t_last, h_abs, h_abs_old, err_old, rtol, atol, newton_tol;
  long max_steps;
  int have_old, have_sol, current_jac, lu_valid, failed;
  double y[{M}NX], f[{M}NX], y_old[{M}NX], Z[3][{M}NX], Q[3][{M}NX];
}} {prefix}radau;
int {prefix}radau_init({prefix}radau *r, double t0, const double *x0, double t_bound, double rtol, double atol,
                       long max_steps);
int {prefix}radau_to({prefix}radau *r, double t, double *x);
int {prefix}rk4(double t0, double t1, double *x, long substeps, {prefix}stats *st);
#ifdef __cplusplus
}}
#endif
#endif
"""
    mu = R["MU_COMPLEX"]
    source = f"""/* Integrators of scene {_ident(P.scene.name)}: see {prefix}solver.h. Generated by `axbeam export`;
   do not edit.
   The Radau IIA integrator follows scipy.integrate.Radau (scipy/integrate/_ivp/radau.py,
   BSD-3-Clause, Copyright (c) 2001-2002 Enthought, Inc. and 2003- SciPy Developers), itself after
   Hairer & Wanner's RADAU5; the complex linear system is solved in its real 2 NX form. */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <string.h>
#include "{prefix}scene.h"
#include "{prefix}solver.h"

#define NX {M}NX
#define NEWTON_MAXITER 6
static const double C[3] = {{{arr(R["C"])}}};
static const double E[3] = {{{arr(R["E"])}}};
static const double MU_REAL = {_num(R["MU_REAL"])}, MU_RE = {_num(mu.real)}, MU_IM = {_num(mu.imag)};
static const double T[3][3] = {{{rows(R["T"])}}};
static const double TI[3][3] = {{{rows(R["TI"])}}};
static const double PP[3][3] = {{{rows(R["P"])}}};

static double J[NX * NX], LR[NX * NX], LC[4 * NX * NX], K[4][NX], F3[3][NX], W[3][NX], dW[3][NX];
static double work[2 * NX], ynew[NX], err[NX], scale[NX];
static int pr[NX], pc[2 * NX];

/* LU with partial pivoting of the n x n column-major A in place; 1 when singular */
static int lu(int n, double *A, int *piv) {{
  for (int k = 0; k < n; ++k) {{
    int p = k;
    for (int i = k + 1; i < n; ++i)
      if (fabs(A[i + k * n]) > fabs(A[p + k * n])) p = i;
    piv[k] = p;
    if (A[p + k * n] == 0.0 || !isfinite(A[p + k * n])) return 1;
    if (p != k)
      for (int j = 0; j < n; ++j) {{
        const double s = A[k + j * n]; A[k + j * n] = A[p + j * n]; A[p + j * n] = s;
      }}
    const double d = 1.0 / A[k + k * n];
    for (int i = k + 1; i < n; ++i) A[i + k * n] *= d;
    for (int j = k + 1; j < n; ++j) {{
      const double g = A[k + j * n];
      if (g != 0.0)
        for (int i = k + 1; i < n; ++i) A[i + j * n] -= A[i + k * n] * g;
    }}
  }}
  return 0;
}}

/* A x = b for lu's factors: the row swaps first (lu swaps whole rows, as LAPACK's getrf), then L, U */
static void lu_solve(int n, const double *A, const int *piv, double *b) {{
  for (int k = 0; k < n; ++k) {{
    const int p = piv[k];
    if (p != k) {{ const double s = b[k]; b[k] = b[p]; b[p] = s; }}
  }}
  for (int k = 0; k < n; ++k)
    for (int i = k + 1; i < n; ++i) b[i] -= A[i + k * n] * b[k];
  for (int k = n - 1; k >= 0; --k) {{
    b[k] /= A[k + k * n];
    for (int i = 0; i < k; ++i) b[i] -= A[i + k * n] * b[k];
  }}
}}

static int rhs(double t, const double *x, double *dx, {prefix}stats *st) {{
  ++st->fevals;
  return {prefix}scene_rhs(t, x, dx);
}}

static double rms(const double *v, const double *sc) {{
  double s = 0.0;
  for (int i = 0; i < NX; ++i) s += (v[i] / sc[i]) * (v[i] / sc[i]);
  return sqrt(s / NX);
}}

/* LR = MU_REAL/h I - J; LC = the real form [[a I - J, -b I], [b I, a I - J]] of (a + i b)/h I - J */
static int factor(double h, {prefix}stats *st) {{
  const double a = MU_RE / h, b = MU_IM / h, m = MU_REAL / h;
  const int n2 = 2 * NX;
  for (int j = 0; j < NX; ++j)
    for (int i = 0; i < NX; ++i) {{
      const double v = -J[i + j * NX];
      LR[i + j * NX] = v + (i == j ? m : 0.0);
      LC[i + j * n2] = LC[(i + NX) + (j + NX) * n2] = v + (i == j ? a : 0.0);
      LC[(i + NX) + j * n2] = i == j ? b : 0.0;
      LC[i + (j + NX) * n2] = i == j ? -b : 0.0;
    }}
  st->lus += 2;
  return lu(NX, LR, pr) || lu(n2, LC, pc);
}}

/* the collocation system by simplified Newton (scipy's solve_collocation_system); 1 converged,
   0 not, negative: a right-hand side code */
static int collocation({prefix}radau *r, double h, int *n_iter, double *rate) {{
  double dw_old = -1.0;
  *rate = -1.0;
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < NX; ++i) W[k][i] = TI[k][0] * r->Z[0][i] + TI[k][1] * r->Z[1][i] + TI[k][2] * r->Z[2][i];
  for (int it = 0; it < NEWTON_MAXITER; ++it) {{
    *n_iter = it + 1;
    for (int k = 0; k < 3; ++k) {{
      for (int i = 0; i < NX; ++i) ynew[i] = r->y[i] + r->Z[k][i];
      const int s = rhs(r->t + C[k] * h, ynew, F3[k], &r->st);
      if (s == {M}ERANGE) return 0;                 /* a stage outside the table: a smaller step */
      if (s) return -s;
      for (int i = 0; i < NX; ++i)
        if (!isfinite(F3[k][i])) return 0;
    }}
    const double m = MU_REAL / h, a = MU_RE / h, b = MU_IM / h;
    for (int i = 0; i < NX; ++i) {{
      dW[0][i] = TI[0][0] * F3[0][i] + TI[0][1] * F3[1][i] + TI[0][2] * F3[2][i] - m * W[0][i];
      work[i] = TI[1][0] * F3[0][i] + TI[1][1] * F3[1][i] + TI[1][2] * F3[2][i] - (a * W[1][i] - b * W[2][i]);
      work[i + NX] = TI[2][0] * F3[0][i] + TI[2][1] * F3[1][i] + TI[2][2] * F3[2][i] - (a * W[2][i] + b * W[1][i]);
    }}
    lu_solve(NX, LR, pr, dW[0]);
    lu_solve(2 * NX, LC, pc, work);
    memcpy(dW[1], work, sizeof(double) * NX);
    memcpy(dW[2], work + NX, sizeof(double) * NX);
    double s2 = 0.0;
    for (int k = 0; k < 3; ++k)
      for (int i = 0; i < NX; ++i) s2 += (dW[k][i] / scale[i]) * (dW[k][i] / scale[i]);
    const double dw = sqrt(s2 / (3 * NX));
    if (dw_old >= 0.0) *rate = dw / dw_old;
    if (*rate >= 0.0 && (*rate >= 1.0 || pow(*rate, NEWTON_MAXITER - it) / (1.0 - *rate) * dw > r->newton_tol))
      return 0;
    for (int k = 0; k < 3; ++k)
      for (int i = 0; i < NX; ++i) W[k][i] += dW[k][i];
    for (int k = 0; k < 3; ++k)
      for (int i = 0; i < NX; ++i) r->Z[k][i] = T[k][0] * W[0][i] + T[k][1] * W[1][i] + T[k][2] * W[2][i];
    if (dw == 0.0 || (*rate >= 0.0 && *rate / (1.0 - *rate) * dw < r->newton_tol)) return 1;
    dw_old = dw;
  }}
  return 0;
}}

static double predict_factor(const {prefix}radau *r, double h_abs, double e) {{
  double mult = 1.0;
  if (r->have_old && e != 0.0) mult = h_abs / r->h_abs_old * pow(r->err_old / e, 0.25);
  return fmin(1.0, mult) * pow(e, -0.25);
}}

static int jacobian({prefix}radau *r) {{
  ++r->st.jevals;
  r->current_jac = 1;
  r->lu_valid = 0;
  return {prefix}scene_jac(r->t, r->y, J);
}}

/* one accepted step (scipy's Radau._step_impl) */
static int step({prefix}radau *r) {{
  const double t = r->t, min_step = 10.0 * fabs(nextafter(t, INFINITY) - t);
  double h_abs = r->h_abs, e = 0.0, rate = -1.0, h = 0.0;
  int rejected = 0, n_iter = 0, status;
  if (h_abs < min_step) {{ h_abs = min_step; r->have_old = 0; }}
  for (;;) {{
    if (h_abs < min_step) return {M}ESTEP;
    double t_new = t + h_abs;
    if (t_new > r->t_bound) t_new = r->t_bound;
    h = t_new - t;
    h_abs = fabs(h);
    for (int k = 0; k < 3; ++k) {{                           /* the guess: the last polynomial */
      const double s = (t + C[k] * h - r->t_old) / (r->t - r->t_old);
      for (int i = 0; i < NX; ++i)
        r->Z[k][i] = r->have_sol ? r->y_old[i] + s * (r->Q[0][i] + s * (r->Q[1][i] + s * r->Q[2][i])) - r->y[i] : 0.0;
    }}
    for (int i = 0; i < NX; ++i) scale[i] = r->atol + fabs(r->y[i]) * r->rtol;
    int converged = 0;
    for (;;) {{
      if (!r->lu_valid) {{
        if (factor(h, &r->st)) break;                           /* singular: a smaller step */
        r->lu_valid = 1;
      }}
      converged = collocation(r, h, &n_iter, &rate);
      if (converged < 0) return -converged;
      if (converged || r->current_jac) break;
      if ((status = jacobian(r))) return status;
    }}
    if (converged != 1) {{
      h_abs *= 0.5;
      r->lu_valid = 0;
      ++r->st.rejected;
      continue;
    }}
    for (int i = 0; i < NX; ++i) {{
      ynew[i] = r->y[i] + r->Z[2][i];
      const double ze = (E[0] * r->Z[0][i] + E[1] * r->Z[1][i] + E[2] * r->Z[2][i]) / h;
      K[0][i] = ze;
      err[i] = r->f[i] + ze;
      scale[i] = r->atol + fmax(fabs(r->y[i]), fabs(ynew[i])) * r->rtol;
    }}
    lu_solve(NX, LR, pr, err);
    e = rms(err, scale);
    const double safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter);
    if (rejected && e > 1.0) {{
      for (int i = 0; i < NX; ++i) K[1][i] = r->y[i] + err[i];
      status = rhs(t, K[1], err, &r->st);
      if (status && status != {M}ERANGE) return status;
      for (int i = 0; i < NX; ++i) err[i] = status ? INFINITY : err[i] + K[0][i];
      if (!status) lu_solve(NX, LR, pr, err);
      e = rms(err, scale);
    }}
    if (!isfinite(e)) e = 1e10;
    if (e > 1.0) {{
      h_abs *= fmax(0.2, safety * predict_factor(r, h_abs, e));
      r->lu_valid = 0;
      rejected = 1;
      ++r->st.rejected;
      continue;
    }}
    const int recompute = n_iter > 2 && rate > 1e-3;
    double fac = fmin(10.0, safety * predict_factor(r, h_abs, e));
    if (!recompute && fac < 1.2) fac = 1.0;
    else r->lu_valid = 0;
    r->h_abs_old = r->h_abs;
    r->err_old = e;
    r->have_old = 1;
    r->h_abs = h_abs * fac;
    memcpy(r->y_old, r->y, sizeof r->y);
    memcpy(r->y, ynew, sizeof r->y);
    r->t_old = t;
    r->t = t_new;
    for (int k = 0; k < 3; ++k)                                   /* Q = Z^T P */
      for (int i = 0; i < NX; ++i) r->Q[k][i] = r->Z[0][i] * PP[0][k] + r->Z[1][i] * PP[1][k] + r->Z[2][i] * PP[2][k];
    r->have_sol = 1;
    ++r->st.steps;
    r->st.h = h;
    for (int i = 0; i < NX; ++i)
      if (!isfinite(r->y[i])) return {M}ESTEP;
    if ((status = rhs(r->t, r->y, r->f, &r->st))) return status;
    if (recompute) return jacobian(r);
    r->current_jac = 0;
    return 0;
  }}
}}

int {prefix}radau_init({prefix}radau *r, double t0, const double *x0, double t_bound, double rtol, double atol,
                       long max_steps) {{
  if (r == NULL || x0 == NULL || !isfinite(t0) || !isfinite(t_bound) || !(t_bound > t0) || !(rtol >= 1e-14)
      || !(rtol <= 1.0) || !(atol > 0.0) || !isfinite(atol) || max_steps < 1) return {M}EBADARG;
  memset(r, 0, sizeof *r);
  r->t = r->t_old = r->t_last = t0;
  r->t_bound = t_bound;
  r->rtol = rtol;
  r->atol = atol;
  r->max_steps = max_steps;
  r->newton_tol = fmax(10.0 * DBL_EPSILON / rtol, fmin(0.03, sqrt(rtol)));
  memcpy(r->y, x0, sizeof r->y);
  int status = rhs(t0, r->y, r->f, &r->st);
  if (!status) status = jacobian(r);
  if (status) {{ r->failed = 1; r->st.t_fail = t0; return status; }}
  /* the first step (scipy's select_initial_step, order 3) */
  for (int i = 0; i < NX; ++i) scale[i] = atol + fabs(r->y[i]) * rtol;
  const double d0 = rms(r->y, scale), d1 = rms(r->f, scale);
  double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  h0 = fmin(h0, t_bound - t0);
  for (int i = 0; i < NX; ++i) ynew[i] = r->y[i] + h0 * r->f[i];
  status = rhs(t0 + h0, ynew, err, &r->st);
  double d2 = INFINITY;
  if (!status) {{
    for (int i = 0; i < NX; ++i) err[i] -= r->f[i];
    d2 = rms(err, scale) / h0;
  }}
  const double h1 = (d1 <= 1e-15 && d2 <= 1e-15) ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / fmax(d1, d2), 0.25);
  r->h_abs = fmin(100.0 * h0, fmin(h1, t_bound - t0));
  return 0;
}}

int {prefix}radau_to({prefix}radau *r, double t, double *x) {{
  if (r == NULL || x == NULL || r->failed || !(t >= r->t_last) || !(t <= r->t_bound)) return {M}EBADARG;
  for (long n = 0; r->t < t; ++n) {{
    int status = n >= r->max_steps ? {M}ESTEPS : step(r);
    if (status) {{ r->failed = 1; r->st.t_fail = r->t; return status; }}
  }}
  r->t_last = t;
  if (t == r->t || !r->have_sol) {{ memcpy(x, r->y, sizeof r->y); return 0; }}
  const double s = (t - r->t_old) / (r->t - r->t_old);
  for (int i = 0; i < NX; ++i) x[i] = r->y_old[i] + s * (r->Q[0][i] + s * (r->Q[1][i] + s * r->Q[2][i]));
  return 0;
}}

int {prefix}rk4(double t0, double t1, double *x, long substeps, {prefix}stats *st) {{
  if (x == NULL || st == NULL || !(t1 >= t0) || substeps < 1 || !isfinite(t0) || !isfinite(t1)) return {M}EBADARG;
  const double h = (t1 - t0) / (double)substeps;
  double *k1 = K[0], *k2 = K[1], *k3 = K[2], *k4 = K[3], *y = work;
  for (long j = 0; j < substeps; ++j) {{
    const double t = t0 + (double)j * h;
    int status = rhs(t, x, k1, st);
    for (int i = 0; i < NX && !status; ++i) y[i] = x[i] + 0.5 * h * k1[i];
    if (!status) status = rhs(t + 0.5 * h, y, k2, st);
    for (int i = 0; i < NX && !status; ++i) y[i] = x[i] + 0.5 * h * k2[i];
    if (!status) status = rhs(t + 0.5 * h, y, k3, st);
    for (int i = 0; i < NX && !status; ++i) y[i] = x[i] + h * k3[i];
    if (!status) status = rhs(t + h, y, k4, st);
    if (status) {{ st->t_fail = t; return status; }}
    for (int i = 0; i < NX; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    ++st->steps;
    st->h = h;
    for (int i = 0; i < NX; ++i)
      if (!isfinite(x[i])) {{ st->t_fail = t + h; return {M}ESTEP; }}
  }}
  return 0;
}}
"""
    return header, source


def _program(prefix: str, P, substeps: int) -> str:
    """simulate.c: the command-line program over the plain-C API."""
    M = prefix.upper()
    n_out = len(P.t_out) - 1
    t_end = float(P.t_out[-1])
    names = ",".join(["t", *output_names(P.scene)])
    return f"""/* Simulation of scene {_ident(P.scene.name)} (model {P.model.key}), no Python needed.
   Generated by `axbeam export`; do not edit.

   Usage:  ./simulate [OPTIONS] [SUBSTEPS]
     prints CSV: a header line of column names, then one row per output time
     t_k = k t_end / {n_out}, t_end = {t_end!r} s. Columns (units in {prefix}scene.h):
       {names}
     --columns A,B,...  the columns to print, in this order (default: all; t is always first)
     --method radau     Radau IIA (order 5, implicit, L-stable) with error control (the default; stiff-safe), at
     --rtol R --atol A  the tolerances (default: the scene's solver.rtol, solver.atol)
     --max-steps K      most steps between two output times (default: the scene's solver.max_steps)
     --method rk4       fixed-step RK4 with --substeps S steps per output interval (default {substeps});
                        a bare number SUBSTEPS means --method rk4 --substeps SUBSTEPS
     --stats            counters on stderr at the end: steps, rejected, fevals, jevals, lus
     --help             this usage line and the column names
           ./simulate --coef L     prints coef and dcoef/dl at length L [m] ({prefix}coef)
   Exit status: 0 done; 1 the integration failed (a generated function failed, l left the table,
   too many steps, or a value stopped being finite or the tip deflection exceeded l0: the message
   says where); 2 a bad argument (with the usage line); 3 writing the output failed (a full disk,
   a closed stdout). Every failure prints one message on stderr. Only the plain-C API of
   {prefix}scene.h, {prefix}solver.h and {prefix}table.h is used. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "{prefix}scene.h"
#include "{prefix}solver.h"
#include "{prefix}table.h"

#define NX {M}NX
#define NY {M}NY
#define NAMES {prefix}scene_output_names
static const long SUBSTEPS = {substeps};
#define MAX_SUBSTEPS {MAX_SUBSTEPS}L
static const double L0 = {_num(P.scene.beam.l0)};        /* m, the beam's length */

static int usage(const char *prog, const char *why, const char *arg) {{
  fprintf(stderr, "simulate: %s%s%s\\nusage: %s [--columns A,B,...] [--method radau|rk4] [--rtol R] [--atol A] "
          "[--max-steps K] [--substeps S] [--stats] [SUBSTEPS] | --coef L\\n",
          why, arg ? ": " : "", arg ? arg : "", prog);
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

/* the end of a failure's line: RK4's likely cause */
static void hint(int unstable_rk4, long substeps) {{
  if (unstable_rk4)
    fprintf(stderr, ": the RK4 steps are unstable, too few SUBSTEPS (%ld)? try a larger number, or --method radau",
            substeps);
  fprintf(stderr, "\\n");
}}

static int positive(const char *text, double *v) {{
  char *end;
  errno = 0;
  *v = strtod(text, &end);
  return end != text && *end == '\\0' && errno != ERANGE && isfinite(*v) && *v > 0.0;
}}

static int count(const char *text, long most, long *v) {{
  char *end;
  errno = 0;
  *v = strtol(text, &end, 10);
  return text[0] >= '0' && text[0] <= '9' && *end == '\\0' && errno != ERANGE && *v >= 1 && *v <= most;
}}

static const char *failure(int status) {{
  switch (status) {{
    case {M}EFUNCTION: return "a generated function failed";
    case {M}ERANGE: return "l is outside the coefficient table's range";
    case {M}ESTEPS: return "too many steps (--max-steps, or loosen --rtol/--atol)";
    case {M}ESTEP: return "the state stopped being finite or the step size fell to rounding";
    default: return "an internal error";
  }}
}}

int main(int argc, char **argv) {{
  const char *prog = argc > 0 ? argv[0] : "simulate";
  if ({prefix}scene_init()) {{ fprintf(stderr, "simulate: out of memory\\n"); return 1; }}
  if (argc >= 2 && strcmp(argv[1], "--coef") == 0) {{
    static double coef[{M}NCOEF], dcoef[{M}NCOEF];
    char *end;
    if (argc != 3) return usage(prog, "--coef needs one length L [m]", NULL);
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
  int rk4 = 0, stats = 0, positional = 0, cols[NY + 1], ncols = 0;
  long substeps = SUBSTEPS, max_steps = {prefix}scene_max_steps;
  double rtol = {prefix}scene_rtol, atol = {prefix}scene_atol;
  const char *columns = NULL;
  for (int a = 1; a < argc; ++a) {{
    const char *o = argv[a], *v = a + 1 < argc ? argv[a + 1] : NULL;
    if (strcmp(o, "--stats") == 0) {{ stats = 1; continue; }}
    if (strcmp(o, "--help") == 0) {{
      printf("usage: %s [--columns A,B,...] [--method radau|rk4] [--rtol R] [--atol A] [--max-steps K] [--substeps S] "
             "[--stats] [SUBSTEPS] | --coef L\\ncolumns: t,%s (units in {prefix}scene.h; the options in simulate.c)\\n",
             prog, "{names[2:]}");
      return finish();
    }}
    if (strncmp(o, "--", 2) != 0) {{                  /* the positional SUBSTEPS */
      if (positional++) return usage(prog, "too many arguments", o);
      if (!count(o, MAX_SUBSTEPS, &substeps))
        return usage(prog, "SUBSTEPS must be a whole number from 1 to {MAX_SUBSTEPS}", o);
      rk4 = 1;
      continue;
    }}
    if (v == NULL) return usage(prog, "unknown option or missing value", o);
    ++a;
    if (strcmp(o, "--method") == 0) {{
      if (strcmp(v, "rk4") == 0) rk4 = 1;
      else if (strcmp(v, "radau") == 0) rk4 = 0;
      else return usage(prog, "--method must be radau or rk4", v);
    }} else if (strcmp(o, "--rtol") == 0) {{
      if (!positive(v, &rtol) || rtol < 1e-14 || rtol > 1.0)
        return usage(prog, "--rtol must be a number in [1e-14, 1]", v);
    }} else if (strcmp(o, "--atol") == 0) {{
      if (!positive(v, &atol)) return usage(prog, "--atol must be a finite number > 0", v);
    }} else if (strcmp(o, "--substeps") == 0) {{
      if (!count(v, MAX_SUBSTEPS, &substeps))
        return usage(prog, "--substeps must be a whole number from 1 to {MAX_SUBSTEPS}", v);
    }} else if (strcmp(o, "--max-steps") == 0) {{
      if (!count(v, 1000000000L, &max_steps)) return usage(prog, "--max-steps must be a whole number from 1 to 1e9", v);
    }} else if (strcmp(o, "--columns") == 0) {{
      columns = v;
    }} else {{
      --a;
      return usage(prog, "unknown option", o);
    }}
  }}
  if (columns == NULL) {{
    for (int j = 0; j < NY; ++j) cols[ncols++] = j;
  }} else {{                                     /* names, comma-separated; t (first) is implied */
    const char *p = columns;
    while (*p) {{
      const char *e = strchr(p, ',');
      size_t len = e ? (size_t)(e - p) : strlen(p);
      int found = len == 1 && p[0] == 't' ? -2 : -1;
      for (int j = 0; j < NY && found == -1; ++j)
        if (strlen(NAMES[j]) == len && strncmp(p, NAMES[j], len) == 0) found = j;
      if (found == -1 || ncols >= NY) {{
        fprintf(stderr, "simulate: --columns: unknown or repeated column in \\"%s\\"; the columns are t,%s\\n",
                columns, "{names[2:]}");
        return 2;
      }}
      if (found >= 0) {{
        for (int j = 0; j < ncols; ++j)
          if (cols[j] == found) {{
            fprintf(stderr, "simulate: --columns: %s is repeated in \\"%s\\"\\n", NAMES[found], columns);
            return 2;
          }}
        cols[ncols++] = found;
      }}
      p += len;
      if (*p == ',') ++p;
    }}
  }}
  double x[NX], y[NY];
  {prefix}stats rk = {{0, 0, 0, 0, 0, 0.0, 0.0}};
  static {prefix}radau r;
  memcpy(x, {prefix}scene_x0, sizeof x);
  if (!rk4) {{
    const int s = {prefix}radau_init(&r, 0.0, x, {M}T_END, rtol, atol, max_steps);
    if (s) {{
      fprintf(stderr, "simulate: Radau IIA failed at t = 0 s: %s\\n", failure(s));
      return 1;
    }}
  }}
  if (printf("t") < 0) return write_failed(errno);
  for (int j = 0; j < ncols; ++j)
    if (printf(",%s", {prefix}scene_output_names[cols[j]]) < 0) return write_failed(errno);
  if (printf("\\n") < 0) return write_failed(errno);
  for (long k = 0; k <= {M}N_OUT; ++k) {{
    const double t = {M}T_END * (double)k / {M}N_OUT;
    if (k > 0) {{
      const double t0 = {M}T_END * (double)(k - 1) / {M}N_OUT;
      const int s = rk4 ? {prefix}rk4(t0, t, x, substeps, &rk) : {prefix}radau_to(&r, t, x);
      if (s) {{
        fprintf(stderr, "simulate: %s failed at t = %.17g s: %s", rk4 ? "RK4" : "Radau IIA",
                rk4 ? rk.t_fail : r.st.t_fail, failure(s));
        hint(rk4 && s == {M}ESTEP, substeps);
        return 1;
      }}
    }}
    const int status = {prefix}scene_outputs(t, x, y);
    if (status) {{
      fprintf(stderr, "simulate: the outputs at t = %.17g s failed (%s)\\n", t, failure(status));
      return 1;
    }}
    for (int j = 0; j < NY; ++j)
      if (!isfinite(y[j]) || (j == 3 && fabs(y[j]) > L0)) {{   /* a clamped beam cannot deflect by more than l0 */
        fprintf(stderr, "simulate: %s = %.6g at t = %.17g s is %s", NAMES[j], y[j], t,
                isfinite(y[j]) ? "larger than the beam's length l0" : "not finite");
        if (!rk4) fprintf(stderr, ": the integration is unstable, try a smaller --rtol");
        hint(rk4, substeps);
        return 1;
      }}
    if (printf("%.17g", t) < 0) return write_failed(errno);
    for (int j = 0; j < ncols; ++j)
      if (printf(",%.17g", y[cols[j]]) < 0) return write_failed(errno);
    if (printf("\\n") < 0 || ferror(stdout)) return write_failed(errno);
  }}
  const {prefix}stats *st = rk4 ? &rk : &r.st;
  if (stats)
    fprintf(stderr, "simulate: steps %ld, rejected %ld, fevals %ld, jevals %ld, lus %ld\\n", st->steps, st->rejected,
            st->fevals, st->jevals, st->lus);
  return finish();
}}
"""


def _makefile(prefix: str) -> str:
    lib = f"lib{prefix}scene.a"
    objs = f"{prefix}scene.o {prefix}solver.o {prefix}table.o {prefix}motion.o {prefix}outputs.o {prefix}model.o"
    return f"""# Build the scene's simulation in C (axbeam export; do not edit). No Python needed.
# Default target: ./simulate. {lib}: the scene as a static library (API in {prefix}scene.h,
# integrators in {prefix}solver.h).
CC ?= cc
AR ?= ar
CFLAGS = -Wall -Wextra -O2
all: simulate
simulate: simulate.o {lib}
\t$(CC) $(CFLAGS) -o $@ simulate.o {lib} -lm
{lib}: {objs}
\t$(AR) rcs $@ {objs}
simulate.o: simulate.c {prefix}scene.h {prefix}solver.h {prefix}table.h
{prefix}scene.o: {prefix}scene.c {prefix}scene.h {prefix}model.h {prefix}table.h {prefix}motion.h {prefix}outputs.h
{prefix}solver.o: {prefix}solver.c {prefix}solver.h {prefix}scene.h
{prefix}table.o: {prefix}table.c {prefix}table.h
{prefix}motion.o: {prefix}motion.c {prefix}motion.h
{prefix}outputs.o: {prefix}outputs.c {prefix}outputs.h
{prefix}model.o: {prefix}model.c {prefix}model.h
# CasADi's generated signatures carry (iw, w, mem) whether or not a function uses them: only
# that warning is off for the three CasADi files; every file of ours builds warning-free.
{prefix}motion.o {prefix}outputs.o {prefix}model.o: CFLAGS += -Wno-unused-parameter
%.o: %.c
\t$(CC) $(CFLAGS) -c $< -o $@
clean:
\trm -f simulate {lib} *.o
.PHONY: all clean
"""


def export_c(scene, out, substeps: int | None = None, log=None, fmu: bool = False) -> Path:
    """Write the scene's C program into `out` (new or empty folder), with fmu=True also
    out/<name>.fmu (runtime/export/fmu.py); returns the folder."""
    from axbeam.runtime.integrate.simulate import Problem
    from axbeam.runtime.system.hub import check_supported

    check_supported(scene, "`axbeam export`")

    out = Path(out)
    check_export_out(out)
    P = Problem(scene, log=log)
    prefix, model = P.model.prefix, P.model
    out.mkdir(parents=True, exist_ok=True)
    for name in (prefix + "model.c", prefix + "model.h"):
        shutil.copyfile(model.folder / name, out / name)
    h, c = _table_files(prefix, P, load_vector_table(P))
    (out / f"{prefix}table.h").write_text(h)
    (out / f"{prefix}table.c").write_text(c)
    for name, fn in (("motion", _motion_function(prefix, P.scene)), ("outputs", _outputs_function(prefix, P))):
        gen = ca.CodeGenerator(f"{prefix}{name}.c", {"with_header": True})
        gen.add(fn)
        gen.generate(str(out) + "/")
    header, source = _scene_files(prefix, P)
    (out / f"{prefix}scene.h").write_text(header)
    (out / f"{prefix}scene.c").write_text(source)
    header, source = _solver_files(prefix, P)
    (out / f"{prefix}solver.h").write_text(header)
    (out / f"{prefix}solver.c").write_text(source)
    (out / "simulate.c").write_text(_program(prefix, P, substeps or _default_substeps(P)))
    (out / "Makefile").write_text(_makefile(prefix))
    if fmu:
        from axbeam.runtime.export.fmu import write_fmu

        write_fmu(P, out)
    return out


def scene_prefix(out: Path) -> str:
    """The symbol prefix (axb_<hash>_) of an exported folder, from its scene header's name."""
    return next(Path(out).glob("*scene.h")).name[: -len("scene.h")]
