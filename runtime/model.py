"""Find, load (or regenerate) the generated model a scene needs; its coefficient tables.

A scene selects a model by what enters the equations' form (basis, n, effects);
the numbers (beam parameters, the length range) enter through the coefficient
table, a Chebyshev interpolant of the grouped coefficients of l built here.
Nothing here imports sympy unless a model has to be (re)generated.
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from ..derive.codegen import GENERATED_DIR, cache_dir, compile_library, model_key, model_spec
from ..modes import ChebTable, make_basis

TABLE_TOL = 1e-12      # relative to the size of each coefficient's terms


def effective_tip(scene) -> tuple[float, float]:
    """Tip mass and inertia the model sees: zero when their effect is off."""
    b, e = scene.beam, scene.effects
    return (b.M_L if e.tip_mass else 0.0), (b.J_L if e.rotary_inertia else 0.0)


def scene_basis(scene):
    M_L, J_L = effective_tip(scene)
    l_ref = scene.modes.l_ref if scene.modes.basis == "frozen" else None
    return make_basis(scene.modes.basis, scene.modes.n, rho_A=scene.beam.rho_A, M_L=M_L, J_L=J_L, l_ref=l_ref)


def scene_spec(scene) -> dict:
    M_L, J_L = effective_tip(scene)
    # clamped-mass modes without a tip body are the (l-independent) clamped-free ones
    l_dependent = scene.modes.basis == "clamped-mass" and (M_L > 0 or J_L > 0)
    return model_spec(scene.modes.basis, l_dependent, scene.modes.n, scene.effects.enabled())


def parameter_vector(scene) -> np.ndarray:
    b = scene.beam
    return np.array([b.rho_A, b.EI, b.l0, b.M_L, b.J_L, b.g, b.kv], float)


@dataclass
class Model:
    """A generated model: its manifest and CasADi Functions."""

    key: str
    folder: Path
    manifest: dict

    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        fns = ca.FileDeserializer(str(self.folder / "model.casadi")).unpack()
        return {f.name(): f for f in fns}

    def __getitem__(self, name) -> ca.Function:
        return self.functions[name]

    @property
    def n(self) -> int:
        return self.manifest["spec"]["n"]

    @property
    def c_file(self) -> Path:
        return self.folder / (self.manifest["c_prefix"] + "model.c")

    def library(self) -> Path:
        """The compiled C of the committed model (built into the cache on first use)."""
        return compile_library(self.c_file)

    def shape_values(self, basis, l: float, bound: bool = False) -> np.ndarray:
        """The shape quantities the coefficient definitions use, at length l.

        bound=True gives each quantity's natural size instead (Cauchy-Schwarz:
        |∫ f g| <= ||f|| ||g||), so that a coefficient which cancels to zero, such
        as an off-diagonal mass-weighted Gram entry, is judged against the size of
        its parts and not against its own rounding noise."""
        cache = {}

        def integral(k, a, b):
            if (k, a, b) not in cache:
                cache[(k, a, b)] = basis.integral(l, k, a, b)
            return cache[(k, a, b)]

        def norm(a, i):
            return np.sqrt(integral(0, a, a)[i, i])

        out = np.empty(len(self.manifest["shapes"]))
        for idx, (kind, *a) in enumerate(self.manifest["shapes"]):
            if kind == "I":
                k, p, q, r, s, i, j = a
                out[idx] = norm((p, q), i) * norm((r, s), j) if bound else integral(k, (p, q), (r, s))[i, j]
            elif kind == "m":
                k, p, q, i = a
                if bound:
                    out[idx] = norm((p, q), i)
                else:
                    if ("m", k, p, q) not in cache:
                        cache[("m", k, p, q)] = basis.moment(l, k, (p, q))
                    out[idx] = cache[("m", k, p, q)][i]
            else:
                p, q, i = a
                if ("t", p, q) not in cache:
                    cache[("t", p, q)] = basis.tip(l, p, q)
                out[idx] = max(abs(cache[("t", p, q)][i]), norm((p, q), i)) if bound else cache[("t", p, q)][i]
        return out

    def coefficient_values(self, basis, params, ls) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients and their term scales at each l in ls: arrays (len(ls), n_coef)."""
        f = self["coefficients"]
        vals, scales = [], []
        for l in np.atleast_1d(ls):
            vals.append(np.asarray(f(l, params, self.shape_values(basis, float(l)))[0]).ravel())
            scales.append(np.asarray(f(l, params, self.shape_values(basis, float(l), bound=True))[1]).ravel())
        return np.array(vals), np.array(scales)


def _find(key: str) -> Path | None:
    for root in (GENERATED_DIR, cache_dir() / "models"):
        if (root / key / "manifest.json").exists():
            return root / key
    return None


def ensure_model(spec: dict, force: bool = False, log=None, into: Path | None = None) -> Model:
    """The generated model for spec: reused when current, regenerated (with a reason) when not.

    Shipped models live in generated/ (`axbeam derive` writes there: into=GENERATED_DIR);
    a model a run needs that is not shipped is generated into the user cache."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    key = model_key(spec)
    folder = _find(key)
    if folder and into is not None and folder.parent != Path(into):
        folder = None                     # asked for it in `into`: a cached copy elsewhere does not count
    reason = "forced" if force else None
    if folder and not force:
        manifest = json.loads((folder / "manifest.json").read_text())
        if manifest.get("spec") != spec:
            reason = f"manifest spec differs: {manifest.get('spec')} != {spec}"
        elif manifest.get("versions", {}).get("casadi") != ca.__version__:
            reason = f"casadi {manifest['versions'].get('casadi')} -> {ca.__version__}"
        else:
            return Model(key, folder, manifest)
    reason = reason or "not generated yet"
    log(f"axbeam: generating model {key} ({reason}) ...")
    from tqdm import tqdm

    from ..derive.codegen import generate
    # a stage bar on a terminal, once generation has taken 2 s (large n takes a minute)
    with tqdm(total=4, delay=2, disable=None, leave=False, file=sys.stderr,
              bar_format="{desc:<28} {n}/{total} [{elapsed}]") as bar:
        started = []

        def stage(name):
            bar.update(1 if started else 0)
            started.append(name)
            bar.set_description_str(f"model {key}: {name}")
        gen = generate(spec, into or (folder.parent if folder else cache_dir() / "models"), progress=stage)
    return Model(gen.key, gen.folder, gen.manifest)


@dataclass
class CoefficientTable:
    """Chebyshev interpolant of a model's coefficients in s = ln l over [ln a, ln b], for one beam.

    In s the singularity of M = M_L/(rho_A l) and of the powers 1/l^k at l = 0 moves to
    s = -inf: the paper's retraction range needs degree 17 instead of 38 in l (1114 instead of
    1824 nonzero coefficients at tolerance 1e-12), and the table is most of the right-hand side.
    """

    table: ChebTable       # in s = ln l; columns zero to the tolerance have all-zero coefficients

    @classmethod
    def build(cls, model: Model, basis, params, a: float, b: float, tol: float = TABLE_TOL):
        if b - a < 1e-9 * b:                      # fixed length: a constant table
            vals, _ = model.coefficient_values(basis, params, [a])
            return cls(ChebTable(np.log(a), np.log(a) + 1.0, vals.T))
        scale = {}

        def func(s):
            v, size = model.coefficient_values(basis, params, np.exp(s))
            scale["max"] = np.maximum(scale.get("max", 0), size.max(axis=0))
            return v

        t = ChebTable.fit(func, np.log(a), np.log(b), tol=tol, scale=lambda: scale["max"])
        # per column: drop trailing coefficients below tol x the column's term scale
        coef = t.coefficients.copy()
        floor = tol * np.maximum(scale["max"], 1e-300)[:, None]
        small = np.abs(coef) < 0.1 * floor
        keep = ~np.flip(np.cumprod(np.flip(small, axis=1), axis=1).astype(bool), axis=1)
        coef[~keep] = 0.0
        return cls(ChebTable(t.a, t.b, coef))

    @property
    def a(self):
        return float(np.exp(self.table.a))

    @property
    def b(self):
        return float(np.exp(self.table.b))

    def __call__(self, l) -> np.ndarray:
        return self.table(np.log(l))

    def casadi(self, l):
        """The same polynomial as a casadi expression of l (zero coefficients emit no operations)."""
        c = self.table.coefficients
        x = (2 * ca.log(l) - self.table.a - self.table.b) / (self.table.b - self.table.a)
        T = [1.0, x]
        for _ in range(2, c.shape[1]):
            T.append(2 * x * T[-1] - T[-2])
        rows = []
        for j in range(c.shape[0]):
            terms = [c[j, k] * T[k] for k in range(c.shape[1]) if c[j, k] != 0.0]
            rows.append(sum(terms[1:], terms[0]) if terms else ca.SX(0))
        return ca.vertcat(*rows)

    @property
    def operations(self) -> int:
        return int(2 * np.count_nonzero(self.table.coefficients) + 2 * self.table.coefficients.shape[1])
