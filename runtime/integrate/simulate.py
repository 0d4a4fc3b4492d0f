"""Integrate a scene: prescribed or force-driven axial motion, CVODES or scipy.

The state carries W = ∫F U dt and D = ∫2𝒟 dt so the energy balance is
integrated, not summed afterwards:
  prescribed  x = (xi, xi', W, D),        l(t), U, U' from the scene's expression
  force       x = (l, xi, U, xi', W, D),  F(t) from the scene's expression
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from axbeam import interrupt
from axbeam.errors import SceneError, SolverError
from axbeam.expr import kinematics
from axbeam.models import Model, ensure_model, parameter_vector, scene_basis, scene_spec
from axbeam.scene import METHODS, MIN_LENGTH
from axbeam.runtime.integrate.backends import BACKENDS, IMPLICIT, STATUS, WITHOUT_HUB, Failed, Tolerances, solve_dense
from axbeam.runtime.system.glue import CFunction, build_library, cached_library, graph_digest
from axbeam.runtime.system.coefficients import DEGREE_STEP, CoefficientTable, map_chunks
from axbeam.runtime.system.hub import HUB_COLUMNS
from axbeam.runtime.system.state import StateLayout

_GLUES: dict = {}  # glue graphs by (model, motion, degree): a scene with new numbers reuses them

# auto takes the adiabatic method for an undamped eigen basis under prescribed motion above this
# phase_ratio: with W and D under its error control it is then the faster (benchmarks/auto_adiabatic.py,
# rtol 1e-8, clamped-mass n = 4, load ~4.3, four runs: ratio 481 (paper retraction) 0.50-1.03x
# Adams' speed, 1077 2.2-2.4x, 2344 3.6-4.1x; equal near 680; the 1 % retraction, ~13 000,
# completes where Adams stops; docs/results.md). It was 1500 while the frame's products ran on
# BLAS threads, which a busy machine made 2.5-4x slower (Frame.entries, SERIAL_PRODUCT)
ADIABATIC_PHASE_RATIO = 700.0


@dataclass
class Result:
    """What a run produced, in the manner of scipy's OdeResult.

    Named arrays, one row per output time (units: docs/scenes.md): t [s], l [m], U [m/s], F [N],
    tip [m], E, W, D [J], xi (len(t), n) [m], xidot [m/s], beta [-] (eigen bases, else None),
    M_root [N m], Q_root [N] (root loads by the momentum balance, runtime/outputs/loads.py),
    tip_static [m] (the static tip at each length), sigma_root [Pa] (root bending stress, when
    the scene gives the section).
    `y` is the integrator's state as solve_ivp gives it (one row per state, one column per
    time), `sol(t)` the state at any time; `scene` the scene that was run; `to_csv(path)`,
    `plot(folder)`, `to_dataframe()`."""

    t: np.ndarray
    l: np.ndarray
    U: np.ndarray
    F: np.ndarray
    tip: np.ndarray
    E: np.ndarray
    W: np.ndarray
    D: np.ndarray
    xi: np.ndarray  # (len(t), n)
    xidot: np.ndarray
    beta: np.ndarray | None
    status: int
    message: str
    method: str
    stats: dict = field(default_factory=dict)
    scene: object = field(default=None, repr=False)
    problem: object = field(default=None, repr=False)  # the compiled system, for sol(t)
    _loads: tuple | None = field(default=None, repr=False)  # (M_root, Q_root) once asked for
    # the rotating hub (runtime/system/hub.py; None without one): angle [rad], rate [rad/s], torque
    # [N m] and the tip's inertial position [m]
    theta: np.ndarray | None = None
    omega: np.ndarray | None = None
    tau: np.ndarray | None = None
    tip_X: np.ndarray | None = None
    tip_Y: np.ndarray | None = None
    _static: np.ndarray | None = field(default=None, repr=False)  # tip_static once asked for
    t_events: list | None = None  # simulate(events=...): one array of times per event (solve_ivp's)
    y_events: list | None = None  # the states there, one (count, len(y)) array per event

    @property
    def M_root(self) -> np.ndarray | None:
        """Root bending moment [N m] by the momentum balance (runtime/outputs/loads.py), computed when
        first asked for (it costs about one integration of a 400-row run)."""
        return self._root_loads()[0]

    @property
    def Q_root(self) -> np.ndarray | None:
        """Root shear force [N], as M_root."""
        return self._root_loads()[1]

    @property
    def sigma_root(self) -> np.ndarray | None:
        """Bending stress at the root's outer fibre on the +w side [Pa], -M_root c / I (tension > 0;
        the -w fibre carries the opposite); None unless the scene gives the section (beam.section)."""
        beam = self.scene.beam if self.scene is not None else None
        if beam is None or beam.c is None or self.M_root is None:
            return None
        return -self.M_root * beam.c / beam.I

    @property
    def tip_static(self) -> np.ndarray | None:
        """Static tip deflection at each output length [m] (runtime/outputs/loads.py static_tip; with
        a hub at the angle, rate and axial speed of the moment, as initial.static, runtime/system/hub.py):
        tip - tip_static is the vibration about the quasi-static shape."""
        if self._static is None and self.problem is not None:
            from axbeam.runtime.outputs.loads import static_tip
            from axbeam.runtime.system import hub

            self._static = np.full(self.t.size, np.nan)
            ok = np.isfinite(self.l) & (self.l > 0)
            if self.problem.hub:  # at the hub's angle and rate too (runtime/system/hub.py)
                ok &= np.isfinite(self.theta) & np.isfinite(self.omega)
                if ok.any():
                    args = self.l[ok], self.theta[ok], self.omega[ok], self.U[ok]
                    self._static[ok] = hub.static_tip(self.problem, *args)
            elif ok.any():
                self._static[ok] = static_tip(self.problem, self.l[ok])
        return self._static

    def _root_loads(self) -> tuple:
        if self._loads is None:
            if self.problem is None:
                return None, None
            from axbeam.runtime.outputs.loads import root_loads

            X = self.y.T
            ok = np.all(np.isfinite(X), axis=1)
            M, Q = np.full(self.t.size, np.nan), np.full(self.t.size, np.nan)
            if ok.any():
                M[ok], Q[ok] = root_loads(self.problem, self.t[ok], X[ok])
            self._loads = (M, Q)
        return self._loads

    @property
    def success(self) -> bool:
        """status >= 0: finished (0) or stopped by a terminal event (1), as solve_ivp."""
        return self.status >= 0

    @property
    def y(self) -> np.ndarray:
        """The state (rows) at the output times (columns), in the integrator's order
        (runtime/system/state.py): prescribed (ξ, ξ̇, W, D), force-driven (l, ξ, U, ξ̇, W, D)."""
        parts = {name: getattr(self, name) for name, _ in self.layout.sizes}
        return np.vstack([parts[name].T if name in ("xi", "xidot") else [parts[name]] for name, _ in self.layout.sizes])

    @property
    def layout(self) -> StateLayout:
        """Which rows of y hold what (runtime/system/state.py)."""
        force = self.scene is not None and self.scene.motion.axial == "force"
        spin = self.scene is not None and self.scene.hub is not None and self.scene.hub.motion == "torque"
        return StateLayout(self.xi.shape[1], force, spin)

    def to_csv(self, path) -> None:
        """trajectory.csv's format: a header line of column names, one row per output time."""
        from axbeam.runtime.outputs.files import write_csv

        write_csv(self, path)

    def to_dataframe(self):
        """The columns as a pandas DataFrame (pandas must be installed)."""
        import pandas

        return pandas.DataFrame(self.columns())

    def plot(self, folder=None) -> dict:
        """The run's plots as matplotlib Figures by file name; with a folder, also saved there."""
        from pathlib import Path

        from axbeam.runtime.outputs.files import figures

        figs = figures(self, title=getattr(self.scene, "name", ""))
        for name, fig in figs.items():
            if folder is not None:
                Path(folder).mkdir(parents=True, exist_ok=True)
                fig.savefig(Path(folder) / name, dpi=110)
        return figs

    def sol(self, t) -> np.ndarray:
        """Dense output, as solve_ivp's `sol`: the state y at any t in [0, t_end] (a column, or one
        column per time), integrated from the output time before it by the run's compiled
        right-hand side at the run's rtol/atol (DOP853; Radau for runs an implicit method made)."""
        ts = np.atleast_1d(np.asarray(t, float))
        finite = np.all(np.isfinite(self.y), axis=0)
        last = self.t[finite][-1] if finite.any() else -np.inf
        if self.problem is None or ts.ndim != 1 or not np.all((ts >= self.t[0]) & (ts <= last)):
            raise ValueError(f"sol(t): t must lie in the computed range [{self.t[0]:g}, {last:g}] s")
        tol = Tolerances.of(self.scene)
        Y, start = np.empty((self.y.shape[0], ts.size)), np.searchsorted(self.t, ts, side="right") - 1
        for k in np.unique(start):
            pick = np.flatnonzero(start == k)
            times = np.sort(np.unique(ts[pick]))
            if times[-1] == self.t[k]:
                Y[:, pick] = self.y[:, [k]]
                continue
            span, implicit = (self.t[k], times[-1]), self.method in IMPLICIT
            run = solve_dense(self.problem, span, self.y[:, k], tol, implicit=implicit, t_eval=times)
            Y[:, pick] = run.y[:, np.searchsorted(times, ts[pick])]
        return Y[:, 0] if np.ndim(t) == 0 else Y

    def resampled(self, t) -> "Result":
        """This run with other output times t (increasing, from 0 to at most t_end): integrated
        again by the same method and compiled system, which costs one integration (for a few
        scattered times sol(t) is cheaper)."""
        t = np.asarray(t, float)
        if not (t.ndim == 1 and t.size >= 2 and t[0] == 0 and np.all(np.diff(t) > 0) and t[-1] <= self.t[-1]):
            raise ValueError(f"resampled(t): t must increase from 0 to at most {self.t[-1]:g} s")
        return simulate(self.scene, method=self.method, problem=self.problem, t_eval=t)

    @property
    def y_layout(self) -> dict[str, slice]:
        """Which rows of y hold what: prescribed motion xi, xidot, W, D; force-driven l, xi, U,
        xidot, W, D (`r.y[r.y_layout["xidot"]]` is r.xidot.T)."""
        return self.layout.slices

    @property
    def nfev(self) -> int | None:
        """Right-hand side evaluations (solve_ivp's name; stats["nfevals"])."""
        return self.stats.get("nfevals")

    @property
    def njev(self) -> int | None:
        """Jacobian evaluations (stats["njevals"]; None for methods without one)."""
        return self.stats.get("njevals")

    @property
    def energy_error(self) -> float:
        """max |E - E(0) - W + D| / max E."""
        return float(np.max(np.abs(self.E - self.E[0] - self.W + self.D)) / np.max(np.abs(self.E)))

    def columns(self) -> dict[str, np.ndarray]:
        cols = {k: getattr(self, k) for k in ("t", "l", "U", "F", "tip", "E", "W", "D")}
        n = self.xi.shape[1]
        cols.update({f"xi_{i + 1}": self.xi[:, i] for i in range(n)})
        cols.update({f"xidot_{i + 1}": self.xidot[:, i] for i in range(n)})
        if self.beta is not None:
            cols.update({f"beta_{i + 1}": self.beta[:, i] for i in range(n)})
        if self.M_root is not None:
            cols.update(M_root=self.M_root, Q_root=self.Q_root)
        if self.tip_static is not None:
            cols.update(tip_static=self.tip_static)
        if self.sigma_root is not None:
            cols.update(sigma_root=self.sigma_root)
        if self.theta is not None:
            cols.update({k: getattr(self, k) for k in HUB_COLUMNS})
        return cols


class Problem:
    """A scene turned into a compiled first-order system and its output map."""

    def __init__(self, scene, model: Model | None = None, log=None, l_range: tuple[float, float] | None = None):
        """l_range: the lengths to tabulate instead of length_range()'s (a drive given at run time:
        the export's --drive rate)."""
        self.scene = scene
        self.basis = scene_basis(scene)
        self.n = scene.modes.n
        self.prescribed = scene.motion.axial == "prescribed"
        self.hub = scene.hub is not None and scene.effects.hub_rotation  # runtime/system/hub.py
        self.layout = StateLayout(self.n, not self.prescribed, spin=self.hub and scene.hub.motion == "torque")
        self.t_out = np.linspace(0.0, scene.time.t_end, int(round(scene.time.t_end / scene.time.dt_out)) + 1)
        a, b = self.l_range = l_range or self.length_range()  # checked before the model is built
        self.model = model or ensure_model(scene_spec(scene), log=log)
        self.p = parameter_vector(scene)
        t0 = time.perf_counter()
        self.table = CoefficientTable.build(self.model, self.basis, self.p, a, b)
        self.beta_table = None
        if self.basis.is_eigen:
            from axbeam.modes import ChebTable

            if self.basis.depends_on_l and b > a:
                self.beta_table = ChebTable.fit(self.basis.roots_many, a, b)
            else:
                beta0 = self.basis.roots(a)
                self.beta_table = lambda ls, deriv=0: np.tile(beta0, (np.size(ls), 1))
        self.table_time = time.perf_counter() - t0
        self.integrators: dict = {}
        self._build()

    @property
    def fixed_length(self) -> bool:
        """A prescribed run at one length (U = 0 throughout): linear with constant coefficients."""
        a, b = self.l_range
        return self.prescribed and b - a < 1e-9 * b

    def length_range(self) -> tuple[float, float]:
        """The lengths the run visits (prescribed) or may visit (force-driven); the validator has
        checked the motion finite on [0, t_end] through both the numpy and casadi routes."""
        s = self.scene
        if self.prescribed:
            # the run's own times too (the outputs; the validator's grid is another): l must stay in
            # [1e-6 l0, l0] wherever the run looks, or the table would be built on lengths it refuses
            ts = np.union1d(np.linspace(0, s.time.t_end, 20001), self.t_out)
            ls = np.asarray(s.motion.l(ts), float) * np.ones(ts.size)
            l0 = s.beam.l0
            bad = ~((ls >= MIN_LENGTH * l0) & (ls <= l0 * (1 + 1e-12)))
            if bad.any():
                i = int(np.argmax(bad))
                raise SceneError(
                    f"`motion.l` leaves [1e-6 l0, l0] = [{MIN_LENGTH * l0:.6g}, {l0!r}] m at t = "
                    f"{ts[i]:.9g} s (l = {ls[i]:.6g} m), between the validator's check points: "
                    f"the run is stopped (docs/scenes.md, Limits)"
                )
            lo, hi = float(ls.min()), float(ls.max())
            pad = 1e-9 * hi
            return lo - pad if hi - lo > pad else lo, hi + pad if hi - lo > pad else lo
        # force-driven: the length is free; tabulate from min(l(0)/2, l0/20) to l0
        return min(0.5 * s.motion.l_init, 0.05 * s.beam.l0), s.beam.l0

    def _build(self):
        """The scene's right-hand side: motion and table evaluation glued to the compiled model.

        The glue (l(t) or F(t), the Chebyshev recurrences of the table, calls into the model's
        library) is small C compiled per motion expression and table degree; the numbers (table
        data, range, chunk start) are its parameter vector, so a new beam compiles nothing. A
        glue already built for a higher degree (up to twice the one needed) is reused, padded."""
        need, link = self.table.padded_degree, (self.model.library(),)
        D = next((d for d in range(need, 2 * need + 2, DEGREE_STEP) if cached_library(self._glue_name(d), link)), need)
        name, (t, x, z, p, u), xdot, jac = self._glue_name(D), *self._glue(D)
        empty = ca.MX(0, 1)
        self.dae = ca.Function(name + "_dae", [t, x, z, p, u], [xdot, empty, empty, empty], ca.dyn_in(), ca.dyn_out())
        rhs = ca.Function(name + "_rhs", [t, x, p], [xdot], ["t", "x", "p"], ["xdot"])
        jac_f = ca.Function(name + "_jac", [t, x, p], [jac], ["t", "x", "p"], ["jac"])
        rows = self.model.n_dynamics
        self.params = self.table.data(rows, D)
        if not self.prescribed:
            self.params = np.r_[0.0, self.params]
        for tabulated in self.drive_tables:  # a tabulated l or F, then a tabulated torque
            self.params = np.r_[self.params, tabulated.params()]
        if self.hub:  # the hub's numbers are data too
            self.params = np.r_[self.params, self.scene.hub.r_h, self.scene.hub.J_h, self.scene.hub.angle0]
        self.ops = {
            "rhs_glue": int(rhs.n_instructions()),
            "table_nonzeros": int(np.count_nonzero(self.table.table.coefficients[:rows])),
            "table_degree": self.table.degree,
            "padded_degree": D,
        }
        t0 = time.perf_counter()
        self.library = build_library(
            name, [self.dae, dae_jacobian(self.dae, [t, x, z, p, u], jac), rhs, jac_f], link=link
        )
        self.compile_time = time.perf_counter() - t0
        self.dae_c = ca.external(self.dae.name(), str(self.library))
        self.rhs_c = CFunction(self.library, rhs)
        self.jac_c = CFunction(self.library, jac_f)

    def _glue(self, D: int, name: bool = False):
        """(dae inputs, xdot, d xdot/dx) of the glue for table degree D, or with name=True its name,
        which ends in a digest of the graph built for one table row (so it identifies the C: the
        row count is in the name, the model in its tag; the full graph carries the table's size,
        rows x (D + 1) parameters, into its serialization: 0.8-2.3 s at n = 60). Both are kept
        per (model, motion, degree), so a scene with new numbers builds neither again."""
        motion = self.scene.motion.l if self.prescribed else self.scene.motion.F
        # a tabulated motion's glue depends on its kind and size only (its values are data in p)
        shape = None if self.motion_table is None else (self.motion_table.kind, self.motion_table.params().size)
        key = (self.model.key, self.prescribed, motion.text if shape is None else shape, D, name)
        if self.hub:  # the hub's motion is compiled in as the axial one is (a fixed angle, a table are data)
            hub, tau = self.scene.hub, self.hub_table
            spin = repr(hub.theta or hub.torque) if tau is None else (tau.kind, tau.params().size)
            key += ("fixed" if hub.motion == "fixed" else spin,)
        if key not in _GLUES:
            if name:
                rows, tag = self.model.n_dynamics, self.model.key.rsplit("-", 1)[-1]
                base = f"axb_{tag}_{'pre' if self.prescribed else 'frc'}{'_hub' if self.hub else ''}_d{D}_r{rows}"
                _GLUES[key] = base + "_" + graph_digest(self._make_glue(D, probe_rows=1))
            else:
                _GLUES[key] = self._make_glue(D)
        return _GLUES[key]

    def _glue_name(self, D: int) -> str:
        return self._glue(D, name=True)

    def _make_glue(self, D: int, probe_rows: int | None = None):
        if self.hub:
            from axbeam.runtime.system import hub

            return hub.glue(self, D, probe_rows)
        m = self.model
        rows = m.n_dynamics if probe_rows is None else probe_rows
        pad = ca.MX(m.n_coef - rows, 1)
        t = ca.MX.sym("t")
        table = self.motion_table
        extra = 0 if table is None else table.params().size  # a tabulated l or F: data in p's tail
        if self.prescribed:
            p = ca.MX.sym("p", 2 + rows * (D + 1) + extra)
            data = p[: 2 + rows * (D + 1)]
            l = self.scene.motion.l(t, ca) if table is None else table.symbolic(t, p[p.numel() - extra :])
            l, U, Udot = kinematics(l, t)
            x = ca.MX.sym("x", self.layout.size)
            part = self.layout.split(x)
            coef = ca.vertcat(CoefficientTable.casadi(l, data, rows, D), pad)
            ode, _, power, dis = m.external("rhs_prescribed")(U, Udot, part["xi"], part["xidot"], coef)
            J = m.external("jac_rhs_prescribed")(U, Udot, part["xi"], part["xidot"], coef)
        else:
            p = ca.MX.sym("p", 3 + rows * (D + 1) + extra)
            data = p[1 : 3 + rows * (D + 1)]
            # CVODES runs a force-driven scene in chunks (to stop where l leaves the table),
            # each from its own t = 0: the chunk's start time is p[0]
            F = self.scene.motion.F(t + p[0], ca) if table is None else table.symbolic(t + p[0], p[p.numel() - extra :])
            F = F if isinstance(F, ca.MX) else ca.MX(F)
            x = ca.MX.sym("x", self.layout.size)
            mech = x[self.layout.mechanical]
            coef, dcoef = CoefficientTable.casadi(self.layout.split(x)["l"], data, rows, D, d_l=True)
            coef, dcoef = ca.vertcat(coef, pad), ca.vertcat(dcoef, pad)
            ode, power, dis = m.external("rhs_force")(mech, F, coef)
            J = m.external("jac_rhs_force")(mech, F, coef, dcoef)
        xdot = ca.vertcat(ode, power, dis)
        jac = ca.densify(ca.horzcat(J, ca.MX(x.numel(), 2)))
        z, u = ca.MX.sym("z", 0), ca.MX.sym("u", 0)
        if probe_rows is not None:
            return ca.Function("probe", [t, x, p], [xdot, jac])
        return (t, x, z, p, u), xdot, jac

    def outputs(self, t, X) -> np.ndarray:
        """(l, U, F, tip, E) at the given times and states (rows), from the full table."""
        m = self.model
        if self.hub:
            from axbeam.runtime.system import hub

            return hub.outputs(self, t, X)
        part = self.layout.split(X)
        xi, xid = part["xi"], part["xidot"]
        if self.prescribed:
            l, U, Udot = self.motion(t)
            coef = np.atleast_2d(self.table(l)).T
            F = map_chunks(m["force_prescribed"], [U, Udot, xi.T, xid.T, coef], len(t), m.key)[0].ravel()
        else:
            l, U = part["l"], part["U"]
            coef = np.atleast_2d(self.table(l)).T
            F = np.asarray(self.scene.motion.F(t), float) * np.ones(len(t))
        q, qd = np.vstack([l, xi.T]), np.vstack([U, xid.T])
        tip = map_chunks(m["tip"], [q, coef], len(t), m.key)[0].ravel()
        E = map_chunks(m["energy"], [q, qd, coef], len(t), m.key)[0].ravel()
        return np.column_stack([l, U, F, tip, E])

    @property
    def motion_table(self):
        """The scene's motion.l_table / motion.F_table (axbeam.tables.Tabulated), or None."""
        from axbeam.tables import Tabulated

        f = self.scene.motion.l if self.prescribed else self.scene.motion.F
        return f if isinstance(f, Tabulated) else None

    @property
    def hub_table(self):
        """A torque-driven hub's hub.torque_table (axbeam.tables.Tabulated), or None."""
        from axbeam.tables import Tabulated

        tau = self.scene.hub.torque if self.hub else None
        return tau if isinstance(tau, Tabulated) else None

    @property
    def drive_tables(self) -> list:
        """The tabulated drives, in the order their data follow the table's in the glue's parameters."""
        return [tb for tb in (self.motion_table, self.hub_table) if tb is not None]

    def motion(self, t):
        """l, U, dU/dt of a prescribed motion at the times t (exact derivatives of the expression,
        or of a table's spline)."""
        if self.motion_table is not None:
            return tuple(np.atleast_1d(v) for v in self.motion_table.derivatives(np.atleast_1d(np.asarray(t, float))))
        if not hasattr(self, "_motion"):
            ts = ca.SX.sym("t")
            self._motion = ca.Function("motion", [ts], list(kinematics(self.scene.motion.l(ts, ca), ts)))
        t = np.atleast_1d(np.asarray(t, float))
        return tuple(v.ravel() for v in map_chunks(self._motion, [t], t.size))

    def initial_state(self) -> np.ndarray:
        s = self.scene
        xi = np.array(s.initial.xi, float)
        xid = np.array(s.initial.xidot, float)
        l0 = float(np.asarray(s.motion.l(0.0))) if self.prescribed else s.motion.l_init
        if self.hub and s.initial.static:  # at rest in the hub's frame at the start's speeds
            from axbeam.runtime.system import hub

            U0 = float(self.motion(0.0)[1][0]) if self.prescribed else s.motion.U_init
            if s.hub.motion == "torque":
                th0, Om0 = s.hub.theta_init, s.hub.omega_init
            else:
                th0, Om0 = hub.angle_at(s, 0.0)
            xi = hub.static_xi(self, l0, U0, th0, Om0)
            return self.layout.join(l=l0, xi=xi, U=U0, xidot=xid, theta=th0, omega=Om0, W=0.0, D=0.0)
        if s.initial.static:  # a physical state: the same in every basis, no projection
            xi = self.static_deflection(l0)
        elif s.initial.xi_basis is not None:  # another basis's coordinates: runtime/system/projection.py
            from axbeam.runtime.system.projection import project_initial

            U0 = float(self.motion(0.0)[1][0]) if self.prescribed else s.motion.U_init
            size = None if s.initial.V0 is None else (lambda d: self._mode1_for_energy(l0, s.initial.V0, d))
            xi, xid = project_initial(s, self.basis, l0, U0, size)
        elif s.initial.V0 is not None:
            xi = self._mode1_for_energy(l0, s.initial.V0)
        spin = (s.hub.theta_init, s.hub.omega_init) if self.hub and s.hub.motion == "torque" else (None, None)
        U0 = None if self.prescribed else s.motion.U_init
        return self.layout.join(l=l0, xi=xi, U=U0, xidot=xid, theta=spin[0], omega=spin[1], W=0.0, D=0.0)

    def static_deflection(self, l: float) -> np.ndarray:
        """xi solving dV/dxi = 0 at length l (V is quadratic in xi, affine with gravity)."""
        return np.asarray(ca.evalf(self.model.static_xi(l, self.table(l)))).ravel()

    def _mode1_for_energy(self, l0: float, V0: float, direction=None) -> np.ndarray:
        """xi = s * mode 1 with V(xi) - V(0) = V0, s > 0 (V is quadratic, affine with gravity).

        For an eigen basis mode 1 is e_1; for hermite-fe it is the first eigenvector of the
        discretised (K, M) at l(0), signed so that its tip deflection is positive."""
        coef, n = self.table(l0), self.n
        q = lambda xi: np.r_[l0, xi]
        if self.hub:  # the hub model's functions, at rest at θ(0) (V does not depend on the rates)
            hub = [0.0, np.sin(self.scene.hub.angle0), np.cos(self.scene.hub.angle0)]
            hub += [self.scene.hub.r_h, self.scene.hub.J_h]
            zero = np.zeros(n)
            if direction is None and not self.basis.is_eigen:
                from scipy.linalg import eigh

                Mff = np.asarray(self.model["hub_mass"](zero, hub, coef))[2:, 2:]
                rest = lambda xi: np.asarray(self.model["hub_rest"](xi, 0.0, zero, hub, coef)).ravel()[2:]
                K = np.column_stack([rest(e) - rest(zero) for e in np.eye(n)])
                direction = eigh((K + K.T) / 2, Mff)[1][:, 0]
                direction *= np.sign(float(self.model["hub_tip"](direction, hub, coef)[0]))
            direction = np.eye(n)[0] if direction is None else direction
            V = lambda s: float(self.model["hub_energy"](s * direction, 0.0, zero, hub, coef)[2])
        elif direction is not None:
            pass  # mode 1 of initial.xi_basis, projected
        elif self.basis.is_eigen:
            direction = np.eye(n)[0]
        else:
            from scipy.linalg import eigh

            Mff = np.asarray(self.model["mass"](q(np.zeros(n)), coef))[1:, 1:]
            k0 = np.asarray(self.model["stiffness"](q(np.zeros(n)), coef)).ravel()[1:]
            K = np.column_stack([np.asarray(self.model["stiffness"](q(e), coef)).ravel()[1:] - k0 for e in np.eye(n)])
            direction = eigh((K + K.T) / 2, Mff)[1][:, 0]
            direction *= np.sign(float(self.model["tip"](q(direction), coef)))
        if not self.hub:
            V = lambda s: float(self.model["energy"](q(s * direction), np.zeros(n + 1), coef)[2])
        c0 = V(0.0)
        a = (V(1.0) + V(-1.0)) / 2 - c0
        b = (V(1.0) - V(-1.0)) / 2
        if a <= 0:
            raise SceneError("`initial.V0`: mode 1 has no elastic energy at l(0)")
        return direction * (-b + np.sqrt(b * b + 4 * a * V0)) / (2 * a)

    def phase_ratio(self) -> float:
        """Cycles of the fastest mode over the run (∫ω_n dt / 2π, what Adams' steps follow) per unit
        of the frame's turning (Σ|Δ ln l|, what the adiabatic method's steps follow), on 2001 points
        of a prescribed motion (eigen bases: ω_n = β_n² sqrt(EI/ρA)/l²)."""
        t = np.linspace(0.0, self.scene.time.t_end, 2001)
        l = self.motion(t)[0]
        beta = self.basis.roots_many(l)[:, -1]
        omega = beta**2 * np.sqrt(self.scene.beam.EI / self.scene.beam.rho_A) / l**2
        cycles = float(np.sum((omega[1:] + omega[:-1]) * np.diff(t)) / (4 * np.pi))
        turning = float(np.sum(np.abs(np.diff(np.log(l)))))
        return cycles / turning if turning > 0 else math.inf

    def choose_method(self) -> str:
        """The exact flow at a fixed length; else Adams for the undamped (oscillatory) beam and BDF
        when damping makes it stiff.

        The rule: BDF when max |Re λ| t_end > 1e3 for the eigenvalues λ of the Jacobian at the
        start, middle and end of a prescribed run (at the start of a force-driven one). Without
        damping every Re λ is O(|U|/l), and a high-n spectrum (ω_n ~ n²) is imaginary: BDF then
        resolves the same oscillations as Adams, at a higher cost per step (hermite-fe n = 16:
        265k BDF steps against 159k Adams steps), so Adams stays the choice, except for hermite-fe
        under prescribed motion: its fastest element mode grows as elements^2 and sets Adams'
        steps, while the adiabatic method's do not depend on the mesh (l = 2 -> 1 m at rtol 1e-9:
        1.7x / 5.0x / 10x faster at 2 / 4 / 8 elements), and for an eigen basis when the fastest
        mode turns through more than ADIABATIC_PHASE_RATIO cycles per unit of ln l (retractions to a
        few % of l0, long holds), where Adams' steps follow the fastest mode and the adiabatic
        method's the frame."""
        if self.hub:  # exact and adiabatic know no hub: Adams, BDF when damping makes it stiff
            if not (self.scene.effects.damping or self.scene.effects.mass_damping):
                return "cvodes-adams"
        elif self.fixed_length:
            return "exact"
        if not (self.scene.effects.damping or self.scene.effects.mass_damping):
            if self.prescribed and (not self.basis.is_eigen or self.phase_ratio() > ADIABATIC_PHASE_RATIO):
                return "adiabatic"
            return "cvodes-adams"
        x0 = self.initial_state()
        times = [0.0] if not self.prescribed else [0.0, self.scene.time.t_end / 2, self.scene.time.t_end]
        rate = max(np.max(np.abs(np.linalg.eigvals(self.jac_c(t, x0, self.params)[0]).real)) for t in times)
        return "cvodes-bdf" if rate * self.scene.time.t_end > 1e3 else "cvodes-adams"


def dae_jacobian(dae: ca.Function, ins: list, jac) -> ca.Function:
    """The Jacobian CasADi's CVODES interface looks up as jac_<dae> in the library: d ode/dx from
    the model's structured Jacobian functions; the other blocks are structurally zero."""
    outs = [ca.MX.sym(f"out_{nm}", dae.sparsity_out(i)) for i, nm in enumerate(dae.name_out())]
    blocks, names = [], []
    for i, o in enumerate(dae.name_out()):
        for j, nm in enumerate(dae.name_in()):
            names.append(f"jac_{o}_{nm}")
            shape = (dae.numel_out(i), dae.numel_in(j))
            blocks.append(jac if (o, nm) == ("ode", "x") else ca.MX(ca.Sparsity(*shape)))
    return ca.Function(
        "jac_" + dae.name(), ins + outs, blocks, dae.name_in() + [f"out_{nm}" for nm in dae.name_out()], names
    )


def simulate(
    scene,
    method: str | None = None,
    problem: Problem | None = None,
    log=None,
    *,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int | None = None,
    overrides=None,
    t_eval=None,
    events=None,
) -> Result:
    """Run a scene; returns a Result (never raises for a failed integration, only for bad input).

    method, rtol, atol, max_steps override the scene's [solver] keys; overrides (a dict or a list
    of "KEY=VALUE" strings) any key, re-validated; t_eval the output times (an increasing array
    from 0 to at most time.t_end, as solve_ivp's t_eval) instead of every time.dt_out; events a
    callable g(t, y) or a named event, or a list of them (runtime/integrate/events.py): the
    Result's t_events, y_events; a terminal one ends the outputs there (status 1)."""
    from axbeam.runtime.integrate import events as ev

    scene, problem, method = start_run(scene, method, problem, log, rtol, atol, max_steps, overrides)
    wanted = [ev.resolve(e, problem) for e in ev.as_list(events)]
    x0 = problem.initial_state()
    if t_eval is None:
        return _with_events(finish_run(problem, scene, x0, *integrate_run(problem, scene, method, x0)), wanted)
    t = np.asarray(t_eval, float)
    t_end = scene.time.t_end
    if not (t.ndim == 1 and t.size >= 2 and t[0] == 0 and np.all(np.diff(t) > 0) and t[-1] <= t_end):
        raise SceneError(
            f"`t_eval` must be an increasing array of at least 2 times from 0 to at most time.t_end = "
            f"{t_end!r} s (got {np.array2string(t.ravel()[:4], precision=4)}{'...' if t.size > 4 else ''})"
        )
    saved, problem.t_out = problem.t_out, t
    try:
        return _with_events(finish_run(problem, scene, x0, *integrate_run(problem, scene, method, x0)), wanted)
    finally:
        problem.t_out = saved


def _with_events(result: Result, wanted: list) -> Result:
    """result with t_events, y_events; cut after the first terminal event (status 1)."""
    if not wanted or result.status < 0:
        return result
    from axbeam.runtime.integrate.events import find

    result.t_events, result.y_events, stop = find(result, wanted, result.method in IMPLICIT)
    if stop is not None:
        keep = result.t <= stop
        for name in ("t", "l", "U", "F", "tip", "E", "W", "D", "xi", "xidot", "beta", *HUB_COLUMNS):
            value = getattr(result, name)
            if value is not None:
                setattr(result, name, value[keep])
        result.status, result.message = 1, STATUS[1].format(t=stop)
    return result


def start_run(scene, method, problem, log, rtol, atol, max_steps, overrides):
    """The scene with its overrides, its Problem and the method to run (auto resolved)."""
    from axbeam.scene import apply_overrides

    options = {f"solver.{k}": v for k, v in (("rtol", rtol), ("atol", atol), ("max_steps", max_steps)) if v is not None}
    scene = apply_overrides(scene, overrides, options)
    if problem is not None:
        _check_problem_scene(problem, scene)
    problem = problem or Problem(scene, log=log)
    method = method or scene.solver.method
    if method not in METHODS:
        raise SceneError(f"`solver.method` must be one of {', '.join(METHODS)} (got {method!r})")
    if method == "auto":
        method = "auto:" + problem.choose_method()
    return scene, problem, method


def _scene_difference(a, b) -> str | None:
    """The first scene key (dotted) whose value differs between scenes a and b, apart from [solver]
    (a run's own settings) and the name, description and source; None if there is none."""
    skip = {"solver", "name", "description", "source"}
    da, db = a.to_dict(), b.to_dict()
    for section in sorted((set(da) | set(db)) - skip):
        va, vb = da.get(section), db.get(section)
        if isinstance(va, dict) and isinstance(vb, dict):
            for key in sorted(set(va) | set(vb)):
                if va.get(key) != vb.get(key):
                    return f"{section}.{key}: {va.get(key)!r} against {vb.get(key)!r}"
        elif va != vb:
            return f"{section}: {va!r} against {vb!r}"
    return None


def _check_problem_scene(problem, scene) -> None:
    """Refuse a `problem` built from another scene than the one to run (it would integrate its
    own scene's system and report this one's name and settings)."""
    if not isinstance(problem, Problem):
        raise SceneError(f"`problem` must be a Problem (got {type(problem).__name__})")
    if problem.scene is scene:
        return
    diff = _scene_difference(scene, problem.scene)
    if diff is not None:
        raise SceneError(
            f"`problem` was built from another scene ({problem.scene.name!r}) than the one to run "
            f"({scene.name!r}): {diff[:200]}; pass problem=Problem(scene) of this scene, or none"
        )


def integrate_run(problem: Problem, scene, method: str, x0):
    """(method, X, stats, status, message, wall): the integration alone (simulate_many runs it in
    threads), by the back end of that name (runtime/integrate/backends.py). "auto:M" is auto's
    choice M, which may fall back to cvodes-adams (the method run is returned)."""
    chosen, method = method.startswith("auto:"), method.removeprefix("auto:")
    tol = Tolerances.of(scene)
    t0 = time.perf_counter()
    status, message, stats = 0, STATUS[0], {}
    try:
        if method in WITHOUT_HUB and problem.hub:
            raise SceneError(f"`solver.method` = {method!r} does not support a rotating hub yet; use cvodes-adams")
        try:
            X, stats = BACKENDS[method](problem, x0, method, tol)
        except SolverError as e:
            if method != "adiabatic":
                raise
            interrupt.check()  # not a frame to fall back from: the user stopped the run
            if not chosen:
                raise Failed(str(e)) from None
            # a frame the method cannot follow (a real eigenvalue: a buckling load; a mode
            # shape that turns too far): auto runs Adams and says why
            method = "cvodes-adams"
            X, stats = BACKENDS[method](problem, x0, method, tol)
            stats["auto_fallback"] = f"adiabatic: {e}"
    except Failed as e:
        status, message, X = -1, str(e), e.partial
    return method, X, stats, status, message, time.perf_counter() - t0


def finish_run(problem: Problem, scene, x0, method: str, X, stats, status, message, wall) -> Result:
    """The Result of an integration: outputs, failure messages, stats."""
    t_out = problem.t_out
    stats.update(
        method=method,
        integration_s=wall,
        table_s=problem.table_time,
        compile_s=problem.compile_time,
        ops=problem.ops,
        table_range=[problem.table.a, problem.table.b],
    )
    if X is None or len(X) < t_out.size:  # a failure: the trajectory up to it, then NaN
        full = np.full((t_out.size, x0.size), np.nan)
        part = np.atleast_2d(x0 if X is None else X)
        full[: len(part)] = part
        X = full
    ok = np.all(np.isfinite(X), axis=1)
    if status == 0 and not ok.all():
        i = int(np.argmin(ok))
        status, message = (
            -1,
            (
                f"the state is not finite from t = {t_out[i]:.6g} s (an initial state "
                f"or a force too large for the model? see `initial` and `motion.F`)"
            ),
        )
    result = _result(problem, X, status, message, method, stats)
    result.scene, result.problem = scene, problem
    outputs = np.column_stack([result.F, result.tip, result.E])
    if result.status == 0 and not np.all(np.isfinite(outputs)):
        i = int(np.argmin(np.all(np.isfinite(outputs), axis=1)))
        result.status = -1
        result.message = (
            f"the outputs are not finite from t = {t_out[i]:.6g} s (an initial state or a "
            f"force too large for the model? see `initial` and `motion.F`)"
        )
    return result


def _result(problem: Problem, X, status, message, method, stats) -> Result:
    t = problem.t_out
    ok = np.all(np.isfinite(X), axis=1)
    out = np.full((t.size, 10 if problem.hub else 5), np.nan)
    if ok.any():
        out[ok] = problem.outputs(t[ok], X[ok])
    l, U, F, tip, E = out.T[:5]
    spin = dict(zip(HUB_COLUMNS, out.T[5:])) if problem.hub else {}
    part = problem.layout.split(X)
    xi, xid = part["xi"], part["xidot"]
    beta = track_beta(problem, t, l, U) if problem.beta_table is not None and ok.all() else None
    return Result(
        t=t,
        l=l,
        U=U,
        F=F,
        tip=tip,
        E=E,
        W=part["W"],
        D=part["D"],
        xi=xi,
        xidot=xid,
        beta=beta,
        status=status,
        message=message,
        method=method,
        stats=stats,
        **spin,
    )


def track_beta(problem: Problem, t, l, U) -> np.ndarray:
    """The beta_i(t) output columns by the scene's `modes.tracking` (issue 2's three methods).

    table (default): the Chebyshev table of exact roots; newton: a safeguarded Newton solve
    from the previous output's roots; ode: the paper's eq. (11) integrated along the run
    (it drifts: see benchmarks/beta_tracking.py). The equations' coefficients always come
    from exact roots at the table nodes, so the choice never changes the dynamics."""
    how, basis = problem.scene.modes.tracking, problem.basis
    if how == "table" or not basis.depends_on_l:
        return problem.beta_table(l)
    from axbeam.modes import tracking

    if how == "newton":
        tracker = tracking.NewtonTracker(basis.n, basis.rho_A, basis.M_L, basis.J_L)
        return np.array([tracker(x) for x in l])
    sol = tracking.integrate_paper(
        lambda s: np.interp(s, t, l),
        lambda s: np.interp(s, t, U),
        (t[0], t[-1]),
        basis.n,
        basis.rho_A,
        basis.M_L,
        basis.J_L,
        rtol=problem.scene.solver.rtol,
        t_eval=t,
    )
    return sol.y.T
