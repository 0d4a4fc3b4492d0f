"""Minimum-time deployment with the axbeam CasADi toolkit (README "Optimal control").

Direct collocation (Radau, degree 3) with a symbolic step h = T/N, |F| <= 1.6 N, |tip| and the root
bending moment bounded at every collocation point, rest to rest in static equilibrium under gravity;
the optimal force is then run through the ordinary runtime (motion.F_table, zoh) as a check.
Run from the repository's root: python docs/examples/min_time.py
"""

import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

import axbeam
from axbeam.runtime.control import ocp

scene = axbeam.load_scene("scenes/force-deployment.toml", ["modes.n=1", "beam.g=9.81"])
fm = ocp.ForceModel(scene, (0.5, 3.0))  # one coefficient table for l in [0.5, 3] m
f, tip, moment, e_vib = fm.dynamics(), fm.tip(), fm.root_moment(), fm.vibration_energy()
N, d, nx = 40, 3, f.size1_in(0)  # intervals, collocation degree, x = (l, xi, U, xidot)
interval = ocp.collocation(f, d)  # (x0, Xc, F, h) -> (x_end, defects)
x0, x1 = fm.static_state(1.0), fm.static_state(1.5)

opti = ca.Opti()
T = opti.variable()
X, F = opti.variable(nx, N + 1), opti.variable(1, N)
Xc = [opti.variable(nx, d) for _ in range(N)]
for k in range(N):
    x_end, defects = interval(X[:, k], Xc[k], F[k], T / N)
    opti.subject_to([defects == 0, X[:, k + 1] == x_end])
    opti.subject_to(opti.bounded(-0.05, tip.map(d)(Xc[k]), 0.05))  # |tip| <= 5 cm
    opti.subject_to(opti.bounded(-10.0, moment.map(d)(Xc[k]), 10.0))  # |M_root| <= 10 N m
opti.subject_to([X[:, 0] == x0, X[:, -1] == x1, opti.bounded(-1.6, F, 1.6), opti.bounded(0.5, T, 3.0)])
opti.minimize(T)
tau = np.linspace(0, 1, N + 1)  # initial guess: a smooth step in 2 s
opti.set_initial(T, 2.0)
opti.set_initial(X, np.outer(x0, 1 - tau) + np.outer(x1, tau))
for k in range(N):
    opti.set_initial(Xc[k], np.outer(x0 + (x1 - x0) * tau[k], np.ones(d)))
opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
sol = opti.solve()
T_opt, F_opt = float(sol.value(T)), np.asarray(sol.value(F)).ravel()

# the check: the optimal F, held on each interval, through axbeam.simulate from static equilibrium
with tempfile.TemporaryDirectory() as tmp:
    csv = Path(tmp) / "F.csv"
    t = np.linspace(0, T_opt, N + 1)
    np.savetxt(csv, np.c_[t, np.r_[F_opt, F_opt[-1]]], delimiter=",", header="t,F", comments="")
    run = axbeam.simulate(
        axbeam.load_scene(
            "scenes/force-deployment.toml",
            [
                "modes.n=1",
                "beam.g=9.81",
                "initial.xi=[0]",
                "initial.static=true",
                f"motion.F_table={csv}",
                "motion.F_interp=zoh",
                f"time.t_end={T_opt!r}",
                f"time.dt_out={T_opt / 400!r}",
            ],
        )
    )
end = np.r_[run.l[-1], run.xi[-1], run.U[-1], run.xidot[-1]]
print(
    f"T = {T_opt:.4f} s, max|F| = {np.abs(F_opt).max():.3f} N, l(T) = {run.l[-1]:.6f} m, "
    f"residual vibration energy {float(e_vib(end)):.2e} J, max|tip| {np.abs(run.tip).max():.4f} m"
)
