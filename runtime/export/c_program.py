"""`axbeam export SCENE --out DIR` (alias `export-c`): a scene's model as C with no Python at run time.

DIR receives a copy of the model's CasADi C (`<prefix>model.c/.h`), the scene's coefficient
table as static data with a Clenshaw evaluator (`<prefix>table.c/.h`), the scene's motion as a
small CasADi-generated function of t (`<prefix>motion.c/.h`: l, U, dU/dt for prescribed
motion, F for force-driven), the scene's plain-C API `<prefix>scene.h/.c` (double arrays only:
initial state, right-hand side, tip, length, with units), `simulate.c` (fixed-step RK4 of the
scene, printing CSV `t,tip` at the scene's output times) and a `Makefile` (`-Wall -Wextra -O2`;
default target `simulate`, also `lib<prefix>scene.a`). <prefix> is `axb_<model hash>_`.

The files' fixed text is in runtime/export/templates/*.in; the functions here compute the
pieces (numbers, tables, the mode-dependent bodies) and template.fill substitutes them.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import casadi as ca
import numpy as np

from axbeam.expr import kinematics
from axbeam.runtime.export.template import fill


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


def _names(prefix: str, P) -> dict[str, str]:
    """The placeholders most templates share: the scene's name for a comment, the model's key,
    the symbol prefix and its upper case (the macros' prefix)."""
    return {"scene": _ident(P.scene.name), "model": P.model.key, "prefix": prefix, "M": prefix.upper()}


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
    both = dict(scene=_ident(P.scene.name), model=P.model.key, prefix=prefix, l_min=repr(lo), l_max=repr(hi))
    h = fill(
        "table.h.in",
        **both,
        slack_short=f"{slack:.3g}",
        M=M,
        ncoef=rows,
        layout=layout,
        nloadv=CV.shape[0],
        load_rows=LOAD_ROWS,
        degree=deg1 - 1,
        loadv_degree=CV.shape[1] - 1,
    )
    c = fill(
        "table.c.in",
        **both,
        slack=repr(slack),
        table_series=_series("TABLE", C, tab.table.a, tab.table.b),
        loadv_series=_series("LOADV", CV, V.a, V.b),
        ncoef=rows,
        table_cols=deg1,
        nloadv=CV.shape[0],
        loadv_cols=CV.shape[1],
    )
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
    from axbeam.runtime.system.hub import HUB_COLUMNS

    return (
        ["l", "U", "F", "tip", "E", "W", "D", "M_root", "Q_root"]
        + (["sigma_root"] if scene.beam.c is not None else [])
        + (list(HUB_COLUMNS) if _has_hub(scene) else [])
    )


def _motion_function(prefix: str, scene) -> ca.Function:
    from axbeam.tables import Tabulated

    axial = scene.motion.l if scene.motion.axial == "prescribed" else scene.motion.F
    drives = (axial, getattr(scene.hub, "torque", None))
    S = ca.MX if any(isinstance(f, Tabulated) for f in drives) else ca.SX  # a table (l, F, τ) indexes by MX only
    t = S.sym("t")
    lift = lambda v: v if isinstance(v, S) else S(v)
    if scene.motion.axial == "prescribed":
        outs, names = list(kinematics(scene.motion.l(t, ca), t)), ["l", "U", "Udot"]
    else:
        outs, names = [lift(scene.motion.F(t, ca))], ["F"]
    if _has_hub(scene) and scene.hub.motion == "torque":
        outs, names = outs + [lift(scene.hub.torque(t, ca))], names + ["tau"]
    elif _has_hub(scene):  # fixed or prescribed: theta(t) and its derivatives
        outs, names = outs + list(kinematics(scene.hub.theta(t, ca), t)), names + ["theta", "Om", "Omd"]
    return ca.Function(prefix + "motion", [t], outs, ["t"], names)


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


DRIVES = ("scene", "rate")  # `axbeam export --drive`: the scene's own drive compiled in, or the length rate as an input
RATE_TERMS = 5  # <prefix>scene_set_rate's u: t_c, U, dU/dt and its first two time derivatives at t_c


def _mode_pieces(prefix: str, mode: str) -> dict[str, str]:
    """The text of <prefix>scene.h/.c that differs between the drives: a prescribed motion compiled in
    ("prescribed"), a force-driven scene ("force") and a prescribed scene whose length rate is an input
    ("rate": l a state, U and dU/dt from <prefix>scene_set_rate). Each body runs with w, the workspace,
    and mo = (l, U, dU/dt) or (F)."""
    motion = "call(w, F_MOTION, (const double *[]){&t}, (double *[]){&mo[0], &mo[1], &mo[2]})"
    if mode == "force":
        state = (
            "x = (l [m], xi [m] (N), U [m/s], xidot [m/s] (N), W [J], D [J]), 2N + 4 entries; the force "
            "F(t) [N] is the scene's motion.F"
        )
        drive = f"""  if (w->force_in != NULL) mo[0] = *w->force_in;
  else if (call(w, F_MOTION, (const double *[]){{&t}}, (double *[]){{&mo[0]}})) return 1;
  if ({prefix}coef(x[0], w->coef, {{dcoef}})) return 2;"""
        rhs = """
  return call(w, F_RHS, (const double *[]){x, &mo[0], w->coef},
              (double *[]){xdot, xdot + 2 * N + 2, xdot + 2 * N + 3});"""
        jac = """
  return call(w, F_JAC, (const double *[]){x, &mo[0], w->coef, w->dcoef}, (double *[]){w->jd});"""
        outs = f"""
  if ({prefix}load_vectors(x[0], w->loadv)) return 2;
  return call(w, F_OUT, (const double *[]){{mo, x, w->coef, w->loadv}}, (double *[]){{y}});"""
        tip = f"""  (void)mo;
  if ({prefix}coef(x[0], w->coef, NULL)) return 2;
  return call(w, F_TIP, (const double *[]){{x, w->coef}}, (double *[]){{tip}});"""
        length = """  (void)mo;
  *l = x[0];
  return 0;"""
        jac_drive = drive.replace("{dcoef}", "w->dcoef")
        drive = drive.replace("{dcoef}", "NULL")
        return {
            "state": state,
            "rhs": drive + rhs,
            "jac": jac_drive + jac,
            "outputs": drive + outs,
            "tip": tip,
            "length": length,
            "rhs_name": "rhs_force",
            "locals": "double mo[1];",
            "drive_doc": f"""   void {prefix}scene_set_force(const double *F)
   void {prefix}scene_set_force_w({prefix}scene_work *w, const double *F)
       F [N]: the axial force the functions above use instead of the scene's motion.F (read at each
       call, so the caller may change *F between calls; the memory stays the caller's); NULL: motion.F.
""",
            "drive_decl": f"""
void {prefix}scene_set_force(const double *F);
void {prefix}scene_set_force_w({prefix}scene_work *w, const double *F);""",
            "drive_field": "  const double *force_in;   /* scene_set_force's F, or NULL: motion.F */\n",
            "drive_def": f"""void {prefix}scene_set_force_w({prefix}scene_work *w, const double *F) {{
  if (w == NULL) w = dflt;
  if (w != NULL) w->force_in = F;
}}
void {prefix}scene_set_force(const double *F) {{ {prefix}scene_set_force_w(NULL, F); }}
""",
        }
    if mode == "prescribed":
        state = (
            "x = (xi [m] (N), xidot [m/s] (N), W [J], D [J]), 2N + 2 entries; the length follows the scene's "
            "motion.l: l(t) [m], U(t) [m/s], dU/dt(t) [m/s^2]"
        )
        drive = f"""  if ({motion}) return 1;
  if ({prefix}coef(mo[0], w->coef, NULL)) return 2;"""
        x, off, l = "x", "0", "mo[0]"
        length = f"""  if ({motion}) return 1;
  *l = mo[0];
  return 0;"""
    else:
        state = (
            "x = (l [m], xi [m] (N), xidot [m/s] (N), W [J], D [J]), 2N + 3 entries; dl/dt = U: the length "
            f"rate U [m/s] and dU/dt [m/s^2] are those of {prefix}scene_set_rate, or of the scene's motion.l"
        )
        drive = f"""  if (rate(w, t, mo)) return 1;
  mo[0] = x[0];
  if ({prefix}coef(mo[0], w->coef, NULL)) return 2;"""
        x, off, l = "x + 1", "1", "x[0]"
        length = """  (void)mo;
  *l = x[0];
  return 0;"""
    rhs = f"""
  return call(w, F_RHS, (const double *[]){{&mo[1], &mo[2], {x}, {x} + N, w->coef}},
              (double *[]){{xdot + {off}, NULL, xdot + {off} + 2 * N, xdot + {off} + 2 * N + 1}});"""
    if mode == "rate":
        rhs = "\n  xdot[0] = mo[1];" + rhs
    jac = f"""
  return call(w, F_JAC, (const double *[]){{&mo[1], &mo[2], {x}, {x} + N, w->coef}}, (double *[]){{w->jd}});"""
    outs = f"""
  if ({prefix}load_vectors(mo[0], w->loadv)) return 2;
  return call(w, F_OUT, (const double *[]){{mo, {x}, w->coef, w->loadv}}, (double *[]){{y}});"""
    tip = f"""
  q[0] = {l};
  for (int i = 0; i < N; ++i) q[1 + i] = x[{"i" if mode == "prescribed" else "1 + i"}];
  return call(w, F_TIP, (const double *[]){{q, w->coef}}, (double *[]){{tip}});"""
    tip_drive = (
        drive
        if mode == "prescribed"
        else f"""  (void)mo;
  if ({prefix}coef(x[0], w->coef, NULL)) return 2;"""
    )
    pieces = {
        "state": state,
        "rhs": drive + rhs,
        "jac": drive + jac,
        "outputs": drive + outs,
        "tip": tip_drive + tip,
        "length": length,
        "rhs_name": "rhs_prescribed",
        "locals": "double mo[3], q[NQ]; (void)q;",
        "drive_doc": "",
        "drive_decl": "",
        "drive_field": "",
        "drive_def": "",
    }
    if mode == "rate":
        pieces["drive_doc"] = f"""   int {prefix}scene_set_rate(const double *u)
   int {prefix}scene_set_rate_w({prefix}scene_work *w, const double *u)
       u[{RATE_TERMS}] = (t_c [s], U [m/s], A [m/s^2], A' [m/s^3], A'' [m/s^4]): the length rate the
       functions above use instead of the scene's motion.l: with s = t - t_c,
       dU/dt(t) = A + A' s + A'' s^2 / 2 and U(t) = U + A s + A' s^2 / 2 + A'' s^3 / 6 (so U and dU/dt
       agree); l is the state x[0], dl/dt = U. Read at each call (the caller may change u between
       calls; the memory stays the caller's); NULL: the scene's motion.l (its U(t), dU/dt(t)).
"""
        pieces["drive_decl"] = f"""
int {prefix}scene_set_rate(const double *u);
int {prefix}scene_set_rate_w({prefix}scene_work *w, const double *u);"""
        pieces["drive_field"] = "  const double *rate_in;   /* scene_set_rate's u, or NULL: motion.l */\n"
        pieces["drive_def"] = f"""int {prefix}scene_set_rate_w({prefix}scene_work *w, const double *u) {{
  if (w == NULL) w = dflt;
  if (w == NULL) return {prefix.upper()}EINIT;
  w->rate_in = u;
  return {prefix.upper()}OK;
}}
int {prefix}scene_set_rate(const double *u) {{ return {prefix}scene_set_rate_w(NULL, u); }}

/* mo[1], mo[2] = U, dU/dt at t: the polynomial of scene_set_rate, or the scene's motion */
static int rate(const {prefix}scene_work *w, double t, double *mo) {{
  if (w->rate_in == NULL) return {motion.replace("call(w", "call((" + prefix + "scene_work *)w")};
  const double *u = w->rate_in, s = t - u[0];
  mo[1] = u[1] + s * (u[2] + s * (u[3] / 2.0 + s * u[4] / 6.0));
  mo[2] = u[2] + s * (u[3] + s * u[4] / 2.0);
  return 0;
}}
"""
    return pieces


def _has_hub(scene) -> bool:
    return scene.hub is not None and scene.effects.hub_rotation


def _hub_drive(P):
    """The sizes of a hub scene's mo (the motion function's outputs): the axial part (l, U, dU/dt
    prescribed, or F) and the hub's (theta, Om, dOm/dt of a fixed or prescribed hub, or tau)."""
    axial = 3 if P.prescribed else 1
    return axial, 1 if P.scene.hub.motion == "torque" else 3


def _hub_functions(prefix: str, P) -> list[ca.Function]:
    """A hub scene's right-hand side, its Jacobian, the tip and the output columns as CasADi
    Functions of (mo, x, coef[, dcoef | v]) for code generation, over runtime/system/hub.py's
    rates and point (the glue's and the Python outputs' own) and the momentum balance."""
    from axbeam.runtime.outputs.loads import momentum_balance
    from axbeam.runtime.system.hub import hub_states, point, rates

    scene, m, n = P.scene, P.model, P.n
    na, nh = _hub_drive(P)
    h = hub_states(scene)
    mo = ca.MX.sym("mo", na + nh)
    x = ca.MX.sym("x", 2 * n + h + (2 if P.prescribed else 4))
    coef, dcoef = ca.MX.sym("coef", m.n_coef), ca.MX.sym("dcoef", m.n_coef)
    V = ca.MX.sym("v", LOAD_ROWS, n)
    if P.prescribed:
        l, U, axial, k = mo[0], mo[1], {"Udot": mo[2]}, 2 * n
        xi, xid = x[:n], x[n : 2 * n]
    else:
        l, U, axial, k = x[0], x[n + 1], {"F": mo[0]}, 2 * n + 2
        xi, xid = x[1 : n + 1], x[n + 2 : 2 * n + 2]
    if h:
        theta, Om, spin = x[k], x[k + 1], {"tau": mo[na]}
    else:
        theta, Om, spin = mo[na], mo[na + 1], {"Omd": mo[na + 2]}
    par = ca.DM([scene.hub.r_h, scene.hub.J_h])
    xdot = rates(P, x, coef, U, axial, theta, Om, spin, par)
    jac = ca.jacobian(xdot, x)
    if not P.prescribed:  # l is a state: the coefficients' l-derivative enters column 0
        jac = jac + ca.mtimes(ca.jtimes(xdot, coef, dcoef), ca.DM.eye(x.numel())[0, :])
    row = point(P, x, coef, U, axial, theta, Om, spin, par)
    F, tip, E, tau, tip_X, tip_Y, qdd = row[0], row[1], row[2], row[5], row[6], row[7], row[8:]
    Mr, Qr = momentum_balance(
        scene, lambda r, v: ca.mtimes(V[r, :], v), l, U, qdd[1], xi, xid, qdd[2:], (theta, Om, qdd[0])
    )
    cols = [l, U, F, tip, E, x[x.numel() - 2], x[x.numel() - 1], Mr, Qr]
    if scene.beam.c is not None:
        cols.append(-Mr * scene.beam.c / scene.beam.I)
    cols += [theta, Om, tau, tip_X, tip_Y]
    return [
        ca.Function(prefix + "outputs", [mo, x, coef, V], [ca.vertcat(*cols)], ["in", "x", "coef", "v"], ["y"]),
        ca.Function(prefix + "tip", [mo, x, coef], [tip], ["in", "x", "coef"], ["tip"]),
        ca.Function(prefix + "rhs_hub", [mo, x, coef], [xdot], ["in", "x", "coef"], ["xdot"]),
        ca.Function(
            prefix + "jac_rhs_hub", [mo, x, coef, dcoef], [ca.densify(jac)], ["in", "x", "coef", "dcoef"], ["jac"]
        ),
    ]


def _hub_pieces(prefix: str, P) -> dict[str, str]:
    """_mode_pieces for a hub scene: mo = (l, U, dU/dt | F, theta, Om, dOm/dt | tau) from the
    motion function, F_in and tau_in replacing theirs; the right-hand side, Jacobian, tip and
    outputs generated whole (_hub_functions)."""
    na, nh = _hub_drive(P)
    torque = nh == 1
    n_mo = na + nh
    outs = ", ".join(f"&mo[{i}]" for i in range(n_mo))
    L = "mo[0]" if P.prescribed else "x[0]"
    drive = f"  if (call(w, F_MOTION, (const double *[]){{&t}}, (double *[]){{{outs}}})) return 1;\n"
    if not P.prescribed:
        drive += "  if (w->force_in != NULL) mo[0] = *w->force_in;\n"
    if torque:
        drive += f"  if (w->torque_in != NULL) mo[{na}] = *w->torque_in;\n"
    drive += f"  if ({prefix}coef({L}, w->coef, {{dcoef}})) return 2;"
    dc = "NULL" if P.prescribed else "w->dcoef"
    axial = "l(t), U(t), dU/dt(t) from motion.l" if P.prescribed else "the force F(t) [N] from motion.F"
    spin = "theta(t) from hub.theta" if not torque else "the torque tau(t) [N m] from hub.torque"
    state = (
        ("x = (xi [m] (N), xidot [m/s] (N)" if P.prescribed else "x = (l [m], xi [m] (N), U [m/s], xidot [m/s] (N)")
        + (", theta [rad], omega [rad/s]" if torque else "")
        + f", W [J], D [J]); a rotating hub ([hub] motion = {P.scene.hub.motion}): {axial}, {spin}"
        + "; W = int (F U + tau omega) dt"
    )
    pieces = {
        "state": state,
        "rhs": drive.replace("{dcoef}", "NULL")
        + "\n  return call(w, F_RHS, (const double *[]){mo, x, w->coef}, (double *[]){xdot});",
        "jac": drive.replace("{dcoef}", dc)
        + f"\n  return call(w, F_JAC, (const double *[]){{mo, x, w->coef, {dc}}}, (double *[]){{w->jd}});",
        "outputs": drive.replace("{dcoef}", "NULL")
        + f"""
  if ({prefix}load_vectors({L}, w->loadv)) return 2;
  return call(w, F_OUT, (const double *[]){{mo, x, w->coef, w->loadv}}, (double *[]){{y}});""",
        "tip": drive.replace("{dcoef}", "NULL")
        + "\n  return call(w, F_TIP, (const double *[]){mo, x, w->coef}, (double *[]){tip});",
        "length": drive.split("\n")[0] + f"\n  *l = {L};\n  return 0;",
        "rhs_name": "rhs_hub",
        "locals": f"double mo[{n_mo}];",
        "drive_doc": "",
        "drive_decl": "",
        "drive_field": "",
        "drive_def": "",
    }
    held = ([("force", "F", "N", "motion.F")] if not P.prescribed else []) + (
        [("torque", "tau", "N m", "hub.torque")] if torque else []
    )
    for what, sym, unit, key in held:
        pieces["drive_doc"] += f"""   void {prefix}scene_set_{what}(const double *{sym})
   void {prefix}scene_set_{what}_w({prefix}scene_work *w, const double *{sym})
       {sym} [{unit}]: the {what} the functions above use instead of the scene's {key} (read at each
       call, so the caller may change *{sym} between calls; the memory stays the caller's); NULL: {key}.
"""
        pieces["drive_decl"] += f"""
void {prefix}scene_set_{what}(const double *{sym});
void {prefix}scene_set_{what}_w({prefix}scene_work *w, const double *{sym});"""
        pieces["drive_field"] += f"  const double *{what}_in;   /* scene_set_{what}'s {sym}, or NULL: {key} */\n"
        pieces["drive_def"] += f"""void {prefix}scene_set_{what}_w({prefix}scene_work *w, const double *{sym}) {{
  if (w == NULL) w = dflt;
  if (w != NULL) w->{what}_in = {sym};
}}
void {prefix}scene_set_{what}(const double *{sym}) {{ {prefix}scene_set_{what}_w(NULL, {sym}); }}
"""
    return pieces


def _mode(P, drive: str = "scene") -> str:
    """The export's drive: "prescribed", "force" or "hub" (the scene's own), or "rate" (--drive rate)."""
    if drive == "rate":
        return "rate"
    if _has_hub(P.scene):
        return "hub"
    return "prescribed" if P.prescribed else "force"


def initial_state(P, mode: str):
    """The export's x(0): the run's initial state, with l(0) first for the rate drive."""
    x0 = P.initial_state()  # with the W, D accumulators (zero)
    if mode == "rate":
        x0 = np.concatenate([P.motion(0.0)[0][:1], x0])
    return x0


def _scene_files(prefix: str, P, mode: str) -> tuple[str, str]:
    """(<prefix>scene.h, <prefix>scene.c): the scene's plain-C public API (double arrays only, no
    CasADi types): initial state, right-hand side, its Jacobian, the output columns."""
    force = mode == "force"
    x0 = initial_state(P, mode)
    n_out = len(P.t_out) - 1
    t_end = float(P.t_out[-1])
    x0s = ", ".join(_num(v) for v in x0)
    names = output_names(P.scene)
    from axbeam.runtime.outputs.files import units

    unit = units(names)
    col_doc = "\n".join(f"         y[{i:2d}] {nm:<10} [{unit[nm]}]" for i, nm in enumerate(names))
    hub = mode == "hub"
    pieces = _hub_pieces(prefix, P) if hub else _mode_pieces(prefix, mode)
    jac_name = "jac_" + pieces["rhs_name"]
    jac_rows, jac_cols = (len(x0), len(x0)) if hub else P.model[jac_name].size_out(0)
    force = force or (hub and not P.prescribed)  # l a state: the Jacobian needs dcoef
    ny = len(names)
    header = fill(
        "scene.h.in",
        **_names(prefix, P),
        n=P.n,
        nx=len(x0),
        ny=ny,
        n_out=n_out,
        t_end=repr(t_end),
        state=pieces["state"],
        columns=col_doc,
        drive_doc=pieces["drive_doc"],
        drive_decl=pieces["drive_decl"],
    )
    quoted = lambda xs: ", ".join(_c_string(v) for v in xs)
    source = fill(
        "scene.c.in",
        **_names(prefix, P),
        jac_rows=jac_rows,
        jac_cols=jac_cols,
        jac_index="i + 1 + (j + 1) * NX" if mode == "rate" else "i + j * NX",
        x0=x0s,
        rtol=_num(P.scene.solver.rtol),
        atol=_num(P.scene.solver.atol),
        max_steps=int(P.scene.solver.max_steps),
        scene_name=_c_string(P.scene.name),
        output_names=quoted(names),
        output_units=quoted(unit[nm] for nm in names),
        rhs_name=pieces["rhs_name"],
        rhs_n_in=3 if force or hub else 5,
        rhs_n_out=1 if hub else 3 if force else 4,
        jac_name=jac_name,
        jac_n_in=4 if force or hub else 5,
        motion_n_out=sum(_hub_drive(P)) if hub else 1 if force else 3,
        tip_n_in=3 if hub else 2,
        dcoef_decl=" double dcoef[NCOEF];" if force else "",
        drive_field=pieces["drive_field"],
        drive_def=pieces["drive_def"],
        locals=pieces["locals"],
        rhs=pieces["rhs"],
        jac=pieces["jac"],
        outputs=pieces["outputs"],
        tip=pieces["tip"],
        length=pieces["length"],
    )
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
    header = fill(
        "solver.h.in",
        **_names(prefix, P),
    )
    mu = R["MU_COMPLEX"]
    source = fill(
        "solver.c.in",
        scene=_ident(P.scene.name),
        prefix=prefix,
        M=M,
        C=arr(R["C"]),
        E=arr(R["E"]),
        mu_real=_num(R["MU_REAL"]),
        mu_re=_num(mu.real),
        mu_im=_num(mu.imag),
        T=rows(R["T"]),
        TI=rows(R["TI"]),
        P=rows(R["P"]),
    )
    return header, source


def _program(prefix: str, P, substeps: int) -> str:
    """simulate.c: the command-line program over the plain-C API."""
    n_out = len(P.t_out) - 1
    t_end = float(P.t_out[-1])
    names = ",".join(["t", *output_names(P.scene)])
    return fill(
        "simulate.c.in",
        **_names(prefix, P),
        n_out=n_out,
        t_end=repr(t_end),
        columns=names,
        substeps=substeps,
        max_substeps=MAX_SUBSTEPS,
        l0=_num(P.scene.beam.l0),
        columns_after_t=names[2:],
    )


def _makefile(prefix: str) -> str:
    lib = f"lib{prefix}scene.a"
    objs = f"{prefix}scene.o {prefix}solver.o {prefix}table.o {prefix}motion.o {prefix}outputs.o {prefix}model.o"
    return fill(
        "Makefile.in",
        lib=lib,
        prefix=prefix,
        objs=objs,
    )


def export_c(scene, out, substeps: int | None = None, log=None, fmu: bool = False, drive: str = "scene") -> Path:
    """Write the scene's C program into `out` (new or empty folder), with fmu=True also
    out/<name>.fmu (runtime/export/fmu.py); returns the folder. drive (DRIVES): "scene" compiles the
    scene's motion in; "rate" makes a prescribed scene's length rate the input (l a state)."""
    from axbeam.errors import SceneError
    from axbeam.runtime.integrate.simulate import Problem

    if drive not in DRIVES:
        raise SceneError(f"--drive must be one of {', '.join(DRIVES)} (got {drive!r})")
    if drive == "rate" and _has_hub(scene):
        raise SceneError("--drive rate does not take a rotating hub yet ([hub]): export the scene's own drive")
    if drive == "rate" and scene.motion.axial != "prescribed":
        raise SceneError(
            "--drive rate needs a prescribed motion (motion.axial = \"prescribed\"); a force-driven "
            "scene's input is its force F_in"
        )

    out = Path(out)
    check_export_out(out)
    P = Problem(scene, log=log)
    if drive == "rate":  # the input moves l: tabulate as for a force-driven scene, from min(l/2, l0/20) to l0
        P = Problem(scene, log=log, l_range=(min(0.5 * P.l_range[0], 0.05 * scene.beam.l0), scene.beam.l0))
    prefix, model = P.model.prefix, P.model
    out.mkdir(parents=True, exist_ok=True)
    for name in (prefix + "model.c", prefix + "model.h"):
        shutil.copyfile(model.folder / name, out / name)
    h, c = _table_files(prefix, P, load_vector_table(P))
    (out / f"{prefix}table.h").write_text(h)
    (out / f"{prefix}table.c").write_text(c)
    hub = _has_hub(scene)
    outputs = _hub_functions(prefix, P) if hub else [_outputs_function(prefix, P)]
    for name, fns in (("motion", [_motion_function(prefix, P.scene)]), ("outputs", outputs)):
        gen = ca.CodeGenerator(f"{prefix}{name}.c", {"with_header": True})
        for fn in fns:
            gen.add(fn)
        gen.generate(str(out) + "/")
    mode = _mode(P, drive)
    header, source = _scene_files(prefix, P, mode)
    (out / f"{prefix}scene.h").write_text(header)
    (out / f"{prefix}scene.c").write_text(source)
    header, source = _solver_files(prefix, P)
    (out / f"{prefix}solver.h").write_text(header)
    (out / f"{prefix}solver.c").write_text(source)
    (out / "simulate.c").write_text(_program(prefix, P, substeps or _default_substeps(P)))
    (out / "Makefile").write_text(_makefile(prefix))
    if fmu:
        from axbeam.runtime.export.fmu import write_fmu

        write_fmu(P, out, mode)
    return out


def scene_prefix(out: Path) -> str:
    """The symbol prefix (axb_<hash>_) of an exported folder, from its scene header's name."""
    return next(Path(out).glob("*scene.h")).name[: -len("scene.h")]
