"""Find, load or (re)generate the model a scene needs (both stages use this; see README).

A scene selects a model by what enters the equations' form: the basis, n, the
effects and the generator (spec.model_key). Shipped models live in generated/,
others are generated into the user cache. Nothing here imports sympy unless a
model has to be (re)generated.
"""

from __future__ import annotations

import fcntl
import functools
import os
import importlib.util
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from .build import cache_dir, cache_failure, cache_subdir, compile_library, file_hash
from .errors import BuildError
from .modes import clamped_mass_roots, make_basis
from .spec import model_key, model_spec

# generated/ is mapped to axbeam.generated (next to axbeam/ in a checkout, inside it when installed)
_generated = importlib.util.find_spec("axbeam.generated")
assert _generated is not None and _generated.submodule_search_locations, "axbeam.generated is not installed"
GENERATED_DIR = Path(list(_generated.submodule_search_locations)[0])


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


def beam_frequencies(scene, l: float, count: int = 2) -> np.ndarray:
    """ω_i [rad/s] of the first `count` modes of the beam with its tip body at length l (the
    clamped-mass frequency equation, whatever the scene's basis): β_i² sqrt(EI/ρA)/l²."""
    b = scene.beam
    M_L, J_L = effective_tip(scene)
    beta = clamped_mass_roots(count, M_L / (b.rho_A * l), J_L / (b.rho_A * l**3))
    return beta**2 * np.sqrt(b.EI / b.rho_A) / l**2


def damping_parameters(scene) -> tuple[float, float]:
    """(α [1/s], kv [s]) of the scene's damping: given directly (beam.kv, damping.alpha, damping.kv)
    or from damping.zeta at damping.l_ref (ζ_i = α/(2ω_i) + kv ω_i/2 for modes 1 and 2)."""
    d, b = scene.damping, scene.beam
    if d is None or d.zeta is None:
        return b.alpha, b.kv
    assert d.l_ref is not None
    return d.coefficients(*beam_frequencies(scene, d.l_ref))


def damping_ratios(scene, omega) -> np.ndarray:
    """ζ_i = α/(2ω_i) + kv ω_i/2 of modes of angular frequency ω_i [rad/s] at a fixed length (the
    effects the scene has switched on; exact for every mode of an eigen basis, as C = αM + kv K)."""
    alpha, kv = damping_parameters(scene)
    alpha = alpha if scene.effects.mass_damping else 0.0
    kv = kv if scene.effects.damping else 0.0
    omega = np.asarray(omega, float)
    return alpha / (2 * omega) + kv * omega / 2


def parameter_vector(scene) -> np.ndarray:
    b = scene.beam
    alpha, kv = damping_parameters(scene)
    return np.array([b.rho_A, b.EI, b.l0, b.M_L, b.J_L, b.g, kv, alpha], float)


@dataclass
class Model(Mapping):  # dataclass __eq__ (key, folder, manifest), not Mapping's
    """A generated model: its manifest, CasADi Functions and compiled library.

    A read-only mapping from function name to CasADi Function: `model["mass"]`, `list(model)`,
    `"energy" in model`, `model.items()`."""

    key: str
    folder: Path
    manifest: dict

    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        fns = ca.FileDeserializer(str(self.folder / "model.casadi")).unpack()
        return {f.name(): f for f in fns}

    def __getitem__(self, name) -> ca.Function:
        return self.functions[name]

    def __iter__(self):
        return iter(self.functions)

    def __len__(self) -> int:
        return len(self.functions)

    def __repr__(self) -> str:
        s = self.manifest["spec"]
        return f"Model({self.key!r}: {s['basis']}, n = {s['n']}, effects {s['effects']})"

    @property
    def n(self) -> int:
        return self.manifest["spec"]["n"]

    @property
    def prefix(self) -> str:
        return self.manifest["c_prefix"]

    def static_xi(self, l, coef):
        """The static deflection xi_s = -K^-1 k(l, 0) at length l from the stiffness rows (affine in
        xi; gravity the constant part), as a CasADi expression: of l and coef when they are
        symbols (the optimal-control costs), a number for numbers (ca.evalf)."""
        sym = ca.SX if isinstance(coef, ca.SX) else ca.MX  # SX through the expanded function
        xi = sym.sym("xi", self.n)
        stiffness = self["stiffness"].expand() if sym is ca.SX else self["stiffness"]
        k = stiffness(ca.vertcat(l, xi), coef)[1:]
        zero = ca.DM.zeros(self.n)
        return -ca.solve(ca.substitute(ca.jacobian(k, xi), xi, zero), ca.substitute(k, xi, zero))

    @property
    def c_file(self) -> Path:
        return self.folder / (self.prefix + "model.c")

    def library(self) -> Path:
        """The compiled C of the model (built into the cache on first use)."""
        return compile_library(self.c_file)

    def external(self, name: str) -> ca.Function:
        """A generated function as compiled C, callable from CasADi graphs (and their C)."""
        return ca.external(self.prefix + name, str(self.library()))

    @property
    def n_coef(self) -> int:
        return sum(c["nnz"] for c in self.manifest["coefficients"])

    @property
    def n_dynamics(self) -> int:
        return int(self.manifest["coefficients_dynamics"])

    def atoms_and_bounds(self, basis, l: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The shape atoms at length l, and each entry's natural size (Cauchy-Schwarz:
        |∫ f g| <= ||f|| ||g||), so that a coefficient which cancels to zero, such as an
        off-diagonal mass-weighted Gram entry, is judged against the size of its parts and not
        against its own rounding noise."""
        values, bounds = self.atoms_and_bounds_many(basis, [l])
        return [v[..., 0] for v in values], [b[..., 0] for b in bounds]

    def atoms_and_bounds_many(self, basis, ls) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """atoms_and_bounds at every length of ls, stacked on a last axis ((n, len(ls)) or
        (n, n, len(ls))). The basis' shapes at the quadrature nodes are evaluated for blocks of
        lengths at once (basis.evaluate) and shared by every atom; a basis that does not depend
        on l is evaluated once."""
        ls = np.atleast_1d(np.asarray(ls, float))
        if not basis.depends_on_l:
            values, bounds = self._atoms_at(basis, ls[:1])
            rep = lambda a: np.repeat(a, ls.size, axis=-1)
            return [rep(v) for v in values], [rep(b) for b in bounds]
        step = max(1, int(2e5 // (basis.n * basis.quadrature()[0].size)))  # bounded memory
        parts = [self._atoms_at(basis, ls[i : i + step]) for i in range(0, ls.size, step)]
        join = lambda k: [np.concatenate(z, axis=-1) for z in zip(*(p[k] for p in parts))]
        return join(0), join(1)

    def _atoms_at(self, basis, ls):
        x, w = basis.quadrature()
        parsed = [_parse_atom(name) for name in self.manifest["atoms"]]
        orders = {P for _, P, _, _ in parsed} | {R for _, _, R, _ in parsed if R is not None}
        nodal, tips = basis.evaluate(ls, sorted(orders))  # (L, n, nq) and (L, n)
        norms = {}

        def norm(P):
            if P not in norms:
                norms[P] = np.sqrt(np.einsum("lij,j,lij->li", nodal[P], w, nodal[P]))
            return norms[P]

        values, bounds = [], []
        for kind, P, R, k in parsed:
            if kind == "I":
                v = _products(nodal[P] * (w * x**k), nodal[R])
                b = norm(P)[:, :, None] * norm(R)[:, None, :]
            elif kind == "t":
                v = tips[P]
                b = np.maximum(np.abs(v), norm(P))
            else:
                wk = w * x**k
                v = (nodal[P][0] @ wk)[None] if len(ls) == 1 else np.einsum("lin,n->li", nodal[P], wk)
                b = norm(P)
            values.append(np.moveaxis(v, 0, -1))
            bounds.append(np.moveaxis(b, 0, -1))
        return values, bounds


def _products(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A_l B_l^T for each length l ((L, n, nq) and (L, m, nq) -> (L, n, m)). One length: BLAS, as
    the per-length route always did (a hermite-fe static sag test is sensitive to its rounding at
    1e-14). Many: einsum, because BLAS threads on small stacked products ran 10-30x slower than its
    plain loop on a busy 2-core machine (clamped-mass n = 60, measured)."""
    if A.shape[0] == 1:
        return (A[0] @ B[0].T)[None]
    return np.einsum("lin,ljn->lij", A, B)


@functools.lru_cache(maxsize=None)
def _parse_atom(name: str):
    """'I1_00_10' -> ("I", (0, 0), (1, 0), 1); 't01' -> ("t", (0, 1), None, 0); 'm0_01' -> ("m", ...)."""
    kind = name[0]
    if kind == "t":
        return kind, (int(name[1]), int(name[2])), None, 0
    k, *parts = name[1:].split("_")
    P = (int(parts[0][0]), int(parts[0][1]))
    R = (int(parts[1][0]), int(parts[1][1])) if kind == "I" else None
    return kind, P, R, int(k)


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
        # asked for it in `into` (`axbeam derive`): a current copy elsewhere (a run built it into the
        # cache) is copied over rather than derived again; generation is deterministic (a test
        # regenerates the shipped models byte for byte)
        current = not force and _check(folder, spec)[1] is None
        folder = _copy_model(folder, Path(into), log) if current else None
        if folder is not None:
            return Model(key, folder, _check(folder, spec)[0])
    reason = "forced" if force else None
    if folder and not force:
        manifest, reason = _check(folder, spec)
        if reason is None:
            return Model(key, folder, manifest)
        if folder.parent == GENERATED_DIR and into is None:
            if "damaged" in reason:
                raise BuildError(
                    f"generated/{key} {reason}: regenerate it with `axbeam derive SCENE.toml "
                    f"--force` (or restore it with git)"
                )
            folder = None  # a shipped model for other versions: build a current one in the cache
    reason = reason or "not generated yet"
    root = Path(into or (folder.parent if folder else cache_subdir("models")))
    root.mkdir(parents=True, exist_ok=True)
    # the lock lives in the cache, never beside the model: `axbeam derive` leaves the source tree
    # (generated/) with nothing but the model itself
    try:
        lock = open(cache_subdir("locks") / f"{key}.lock", "w")
    except OSError as exc:
        raise cache_failure(cache_dir() / "locks", exc) from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # concurrent builders of one model: one builds
        if not force and (root / key / "manifest.json").exists():
            manifest, again = _check(root / key, spec)
            if again is None:
                return Model(key, root / key, manifest)
        log(f"axbeam: generating model {key} ({reason}) ...")
        try:
            return _generate(spec, key, root)
        except OSError as exc:  # a read-only or full folder: one line, not a traceback
            raise cache_failure(root, exc, "write a model into") from None


def _copy_model(folder: Path, root: Path, log) -> Path | None:
    """Copy a model folder into root atomically (None if another process got there first with a
    different result: then the caller generates)."""
    import shutil

    root.mkdir(parents=True, exist_ok=True)
    target = root / folder.name
    if target.exists():
        return None
    tmp = root / f".gen-{folder.name}-{os.getpid()}"
    try:
        shutil.copytree(folder, tmp)
        os.rename(tmp, target)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        return None
    log(f"axbeam: model {folder.name} copied from {folder.parent} (already generated there)")
    return target


def _check(folder: Path, spec: dict):
    """(manifest, None) when the model in folder is current and intact, else (None, reason)."""
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
    except (OSError, ValueError) as e:
        return None, f"has a damaged manifest.json ({type(e).__name__})"
    if manifest.get("spec") != spec:
        return None, f"manifest spec differs: {manifest.get('spec')} != {spec}"
    casadi_version = getattr(ca, "__version__", None)
    if manifest.get("versions", {}).get("casadi") != casadi_version:
        return None, f"casadi {manifest['versions'].get('casadi')} -> {casadi_version}"
    for name, digest in manifest.get("files", {}).items():
        path = folder / name
        if not path.exists() or file_hash(path) != digest:
            return None, f"has a damaged or altered {name} (hash differs from its manifest)"
    return manifest, None


def _generate(spec: dict, key: str, root: Path) -> Model:
    from tqdm import tqdm

    from .derive.codegen import generate

    # a stage bar on a terminal, once generation has taken 2 s
    with tqdm(
        total=4, delay=2, disable=None, leave=False, file=sys.stderr, bar_format="{desc:<28} {n}/{total} [{elapsed}]"
    ) as bar:
        started: list[str] = []

        def stage(name):
            bar.update(1 if started else 0)
            started.append(name)
            bar.set_description_str(f"model {key}: {name}")

        gen = generate(spec, root, progress=stage)
    return Model(gen.key, gen.folder, gen.manifest)
