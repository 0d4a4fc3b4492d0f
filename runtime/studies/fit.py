"""Identification of beam numbers from a measured tip signal (`axbeam fit SCENE --data tip.csv
--params EI,kv,M_L --out DIR`): least squares (scipy.optimize.least_squares) on the tip deflection
at the data's times, confidence intervals from the Jacobian at the optimum.

Sensitivities: the parameters reach the equations only through the coefficient table (the beam
numbers folded into the model's coefficients; M_L and J_L also change the mode basis). The
trajectory's derivatives with respect to the table data come from CVODES forward sensitivities
(CasADi's AD through the integrator, the model's MX graph with the table data as the integrator's
parameter), one direction per fitted parameter: d data / d theta_j, the table built at theta_j
+- h (central differences of a cheap, integration-free construction, h = 1e-5 relative, common
padded degree). The initial state's dependence (initial.V0 or initial.static) by the same central
differences of Problem.initial_state.
"""

from __future__ import annotations

import math
import sys

import casadi as ca
import numpy as np

from axbeam.errors import SceneError
from axbeam.expr import kinematics
from axbeam.runtime.integrate.backends import FIT_TOLERANCES, cvodes_integrator
from axbeam.runtime.system import hub

FITTABLE = ("EI", "rho_A", "kv", "M_L", "J_L", "g")
STEP = 1e-5


def read_tip(path) -> tuple[np.ndarray, np.ndarray]:
    """(t, tip) from a CSV with a header naming columns t and tip (trajectory.csv qualifies)."""
    import csv
    import io

    from axbeam.scene import MAX_DATA_BYTES
    from axbeam.tables import MAX_TABLE_ROWS, decode_text, read_bounded

    try:
        raw = read_bounded(path, MAX_DATA_BYTES, f"`--data {path}`")  # /dev/zero, a FIFO: refused
    except FileNotFoundError:
        raise SceneError(f"`--data {path}`: file not found") from None
    except OSError as e:
        raise SceneError(f"`--data {path}` cannot be read ({e.strerror or type(e).__name__})") from None
    if len(raw) > MAX_DATA_BYTES:
        raise SceneError(
            f"`--data {path}` is larger than {MAX_DATA_BYTES} bytes ({MAX_DATA_BYTES // 10**6} MB), "
            f"the most a data file may be (docs/scenes.md, Limits)"
        )
    try:
        text = decode_text(raw)
    except UnicodeDecodeError:
        raise SceneError(f"`--data {path}` is not a UTF-8 text file (a CSV with columns t and tip)") from None
    if text.count("\n") > MAX_TABLE_ROWS + 1:
        raise SceneError(
            f"`--data {path}` has more than {MAX_TABLE_ROWS} rows, the most a data file may have "
            f"(docs/scenes.md, Limits)"
        )
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows or "t" not in rows[0] or "tip" not in rows[0]:
        raise SceneError(f"`--data {path}` must be a CSV whose header names the columns t and tip")
    it, ip = rows[0].index("t"), rows[0].index("tip")
    try:
        data = np.array([[float(r[it]), float(r[ip])] for r in rows[1:] if r], float)
    except (ValueError, IndexError):
        raise SceneError(f"`--data {path}`: every row needs numbers in the t and tip columns") from None
    if data.shape[0] < 2 or not np.all(np.isfinite(data)) or np.any(np.diff(data[:, 0]) <= 0) or data[0, 0] < 0:
        raise SceneError(f"`--data {path}` needs at least 2 finite rows with increasing times t >= 0")
    return data[:, 0], data[:, 1]


def in_rho_A_and_EI(scene):
    """The same beam with beam.rho_A and beam.EI in place of a material and section: fit varies
    those two, and a scene may not give both forms (its E, rho and dimensions fix them)."""
    if scene.beam.section is None:
        return scene
    from axbeam.scene import scene_from_dict

    data = scene.to_dict()
    given = scene.beam.section.keys()
    data["beam"] = {k: v for k, v in data["beam"].items() if k not in given}
    data["beam"].update(rho_A=scene.beam.rho_A, EI=scene.beam.EI)
    return scene_from_dict(data, scene.source)


class TipModel:
    """tip(t; theta) and d tip/d theta for a prescribed-motion scene at the data's times."""

    def __init__(self, scene, names, t):
        if scene.motion.axial != "prescribed":
            raise SceneError("`motion.axial` must be 'prescribed' for `axbeam fit` (got 'force')")
        bad = [k for k in names if k not in FITTABLE]
        if bad or not names or len(set(names)) != len(names):
            raise SceneError(f"`--params` must be distinct names from {', '.join(FITTABLE)} (got {','.join(names)})")
        self.names, self.t = list(names), np.asarray(t, float)
        scene = in_rho_A_and_EI(scene)
        self.scene = scene.replace(**{"time.t_end": float(self.t[-1]), "time.dt_out": float(self.t[-1])})
        self._integ, self.D, self._base = None, None, None

    def scene_at(self, theta):
        return self.scene.replace(**{f"beam.{k}": float(v) for k, v in zip(self.names, theta)})

    def _problem(self, theta):
        from axbeam.runtime.integrate.simulate import Problem

        return Problem(self.scene_at(theta), log=lambda m: None)

    def _build(self, problem, D):
        """The MX right-hand side with the table data as parameter; CVODES over the data's times."""
        m, n = problem.model, problem.n
        t = ca.MX.sym("t")
        l, U, Udot = kinematics(self.scene.motion.l(t, ca), t)
        data = ca.MX.sym("data", 2 + m.n_coef * (D + 1))
        coef = ca.vertcat(problem.table.casadi(l, data, m.n_coef, D))
        spin = hub.hub_states(self.scene) if problem.hub else 0  # θ, θ̇ states of a torque-driven hub
        x = ca.MX.sym("x", 2 * n + spin)
        par = [self.scene.hub.r_h, self.scene.hub.J_h] if problem.hub else None
        if spin:  # torque-driven: τ(t) given, θ's acceleration free as the flexible rows'
            th, Om, tau = x[2 * n], x[2 * n + 1], self.scene.hub.torque(t, ca) + 0 * t
            qdd = hub.accelerations(m, coef, x[:n], U, x[n : 2 * n], Om, th, par, Udot=Udot, tau=tau)[0]
            ode = ca.vertcat(x[n : 2 * n], qdd[2:], Om, qdd[0])
        elif problem.hub:  # a fixed or prescribed hub: theta(t) given, the flexible rows free
            th, Om, Omd = hub.angle(self.scene, t)
            ode = ca.vertcat(x[n:], hub.accelerations(m, coef, x[:n], U, x[n:], Om, th, par, Udot=Udot, Omd=Omd)[0][2:])
        else:
            ode = m["rhs_prescribed"](U, Udot, x[:n], x[n:], coef)[0]
        grid = self.t if self.t[0] > 0 else self.t[1:]
        dae = {"t": t, "x": x, "p": data, "ode": ode}
        self._integ = cvodes_integrator("fit", dae, 0.0, grid, FIT_TOLERANCES, fsens_err_con=True)
        # tip at the data's times from the states: tip(q, coef(l(t)))
        xk, tk = ca.MX.sym("xk", 2 * n + spin), ca.MX.sym("tk")
        xi = xk[:n]
        lk = self.scene.motion.l(tk, ca)
        lk = lk if isinstance(lk, ca.MX) else ca.MX(lk)
        ck = problem.table.casadi(lk, data, m.n_coef, D)
        if problem.hub:
            th, Om = (xk[2 * n], xk[2 * n + 1]) if spin else hub.angle(self.scene, tk)[:2]
            tip = m["hub_tip"](xi, ca.vertcat(Om, ca.sin(th), ca.cos(th), *par), ck)[0]
        else:
            tip = m["tip"](ca.vertcat(lk, xi), ck)
        self._tip = ca.Function("tipk", [tk, xk, data], [tip])
        self._tip = self._tip.map(self.t.size)
        self.D, self.n, self.nx = D, n, 2 * n + spin

    def _function(self):
        """tip and d tip/d theta as one Function of (x0, dx0/dtheta, data, d data/d theta), built once."""
        nx, k, nd = self.nx, len(self.names), self._nd
        th, x0, X0 = ca.MX.sym("th", k), ca.MX.sym("x0", nx), ca.MX.sym("X0", nx, k)
        d0, V = ca.MX.sym("d0", nd), ca.MX.sym("V", nd, k)
        xs, ds = x0 + ca.mtimes(X0, th), d0 + ca.mtimes(V, th)
        xf = self._integ(x0=xs, p=ds)["xf"]
        if self.t[0] == 0:
            xf = ca.horzcat(xs, xf)
        tip = self._tip(self.t.reshape(1, -1), xf, ca.repmat(ds, 1, self.t.size)).T
        J = ca.substitute(ca.jacobian(tip, th), th, ca.DM.zeros(k))
        xv = self._integ(x0=x0, p=d0)["xf"]
        if self.t[0] == 0:
            xv = ca.horzcat(x0, xv)
        value = self._tip(self.t.reshape(1, -1), xv, ca.repmat(d0, 1, self.t.size)).T
        return (
            ca.Function("fit_tip", [x0, d0], [value]),
            ca.Function("fit_tip_jac", [x0, X0, d0, V], [ca.substitute(tip, th, ca.DM.zeros(k)), J]),
        )

    def _table(self, theta):
        """The table data (common degree D) and initial state at theta: no integration, no compile."""
        from axbeam.models import parameter_vector, scene_basis
        from axbeam.runtime.system.coefficients import CoefficientTable

        sc, p = self.scene_at(theta), self._base
        table = CoefficientTable.build(p.model, scene_basis(sc), parameter_vector(sc), p.table.a, p.table.b)
        i = sc.initial
        x0 = (
            self._problem(theta).initial_state()[: self.nx]
            if (i.V0 is not None or i.static or i.xi_basis)
            else p.initial_state()[: self.nx]
        )
        return table, x0

    def evaluate(self, theta, jacobian=True):
        """tip at the data's times and d tip / d theta: (len(t),), (len(t), k)."""
        from axbeam.models import scene_spec

        theta = np.asarray(theta, float)
        if self._integ is None or scene_spec(self.scene_at(theta)) != scene_spec(self._base.scene):
            self._base = self._problem(theta)
            self._build(self._base, self._base.table.padded_degree + 8)
            self._nd = 2 + self._base.model.n_coef * (self.D + 1)
            self._value, self._f = self._function()
        k, D, rows = len(self.names), self.D, self._base.model.n_coef
        tables, x0 = self._table(theta)
        if tables.degree > D:
            raise SceneError(
                f"`--params`: the coefficient table at {dict(zip(self.names, theta))} needs degree "
                f"{tables.degree} > {D}; start closer to the data's values"
            )
        if not jacobian:
            return np.asarray(self._value(x0, tables.data(rows, D))).ravel(), None
        V, X0 = np.zeros((self._nd, k)), np.zeros((self.nx, k))
        for j in range(k):
            h = STEP * max(abs(theta[j]), 1e-3 * _typical(self.names[j], self.scene))
            e = np.zeros(k)
            e[j] = h
            (tp, xp), (tm, xm) = self._table(theta + e), self._table(theta - e)
            if max(tables.degree, tp.degree, tm.degree) > D:
                raise SceneError(
                    f"`--params`: the coefficient table at {self.names[j]} = {theta[j]:.6g} needs "
                    f"degree {max(tp.degree, tm.degree)} > {D}; start closer to the data's values"
                )
            V[:, j] = (tp.data(rows, D) - tm.data(rows, D)) / (2 * h)
            X0[:, j] = (xp - xm) / (2 * h)
        tip, J = self._f(x0, X0, tables.data(rows, D), V)
        return np.asarray(tip).ravel(), np.asarray(J)


def _typical(name, scene):
    b = scene.beam
    return {"EI": b.EI, "rho_A": b.rho_A, "kv": 1e-3, "M_L": b.rho_A * b.l0, "J_L": b.rho_A * b.l0**3, "g": 9.81}[name]


def fit(scene, names, t, tip, theta0=None, progress=None) -> dict:
    """Least squares on tip(t); returns estimates, ci95 (t distribution, J at the optimum), sigma."""
    from scipy import optimize, stats
    from tqdm import tqdm

    model = TipModel(scene, names, t)
    theta0 = np.array([getattr(scene.beam, k) for k in names], float) if theta0 is None else np.asarray(theta0, float)
    scale = np.array([max(abs(v), 1e-3 * _typical(k, scene)) for k, v in zip(names, theta0)])
    bar = tqdm(
        desc="fit", file=sys.stderr, unit="eval", leave=False, disable=None if progress is None else not progress
    )

    def residual(u):
        bar.update(1)
        return model.evaluate(theta0 + u * scale, jacobian=False)[0] - tip

    def jac(u):
        return model.evaluate(theta0 + u * scale)[1] * scale

    lower = np.array([-v / s if k != "g" else -np.inf for k, v, s in zip(names, theta0, scale)])
    res = optimize.least_squares(
        residual, np.zeros(len(names)), jac=jac, bounds=(lower, np.inf), x_scale=1.0, xtol=1e-8, ftol=1e-10, gtol=1e-10
    )
    bar.close()
    theta = theta0 + res.x * scale
    r, J = res.fun, res.jac / scale  # at the optimum: no further integration
    dof = max(1, t.size - len(names))
    s2 = float(r @ r / dof)
    cov = s2 * np.linalg.inv(J.T @ J)
    se = np.sqrt(np.diag(cov))
    half = stats.t.ppf(0.975, dof) * se
    out = {
        k: {"value": float(v), "ci95": [float(v - h), float(v + h)], "std": float(e)}
        for k, v, h, e in zip(names, theta, half, se)
    }
    return {
        "params": out,
        "residual_rms": math.sqrt(s2),
        "points": int(t.size),
        "nfev": int(res.nfev),
        "njev": int(res.njev or 0),
        "status": int(res.status),
        "message": str(res.message),
        "start": {k: float(v) for k, v in zip(names, theta0)},
        "covariance": cov.tolist(),
        "residual": r,
        "fitted_tip": r + tip,
    }


def write_fit(out, scene, names, t, tip, rep: dict) -> None:
    """fit.png (data, fit, residual) and fit.json ({NAME: {value, ci95}}, "_fit", "_units") of
    fit's report rep into the folder out, checked before by check_study_out."""
    from axbeam.runtime.outputs.files import new_figure
    from axbeam.runtime.studies.linearize import save_figure, write_study

    fig, (ax, axr) = new_figure(2, 2.8)
    ax.plot(t, tip * 1e3, ".", ms=2, label="data")
    ax.plot(t, rep["fitted_tip"] * 1e3, label="fit")
    ax.set_ylabel("tip [mm]")
    ax.legend()
    axr.plot(t, rep["residual"] * 1e3, ".", ms=2)
    axr.set_ylabel("residual [mm]")
    fig.suptitle(f"{scene.name}: fit of {', '.join(names)}")
    info = {
        **rep["params"],
        "_fit": {
            k: rep[k] for k in ("residual_rms", "points", "nfev", "njev", "status", "message", "start", "covariance")
        },
        "_units": {
            k: {"EI": "N m^2", "rho_A": "kg/m", "kv": "s", "M_L": "kg", "J_L": "kg m^2", "g": "m/s^2"}[k] for k in names
        },
    }
    write_study(out, "fit", "fit.json", info, {"fit.png": save_figure(fig)})
