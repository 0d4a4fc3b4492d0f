"""Mutation study (issue 14, item 6): plant one physics bug at a time and see whether the tests notice.

The repository at HEAD (`git archive HEAD`: committed files only, never the working tree or
its uncommitted edits) is unpacked into a temporary directory. For each mutant, one exact
string in one file of that copy is replaced (the target must occur exactly once, so the
study fails loudly when the code moves), the tests chosen for that mutant run there with
`python -m pytest -x -q <test ids>`, and the file is restored. Each run has its own fresh
AXBEAM_CACHE, so no compiled model or glue is ever reused across mutants (a mutant in
derive/ also changes the model key, which hashes derive/*.py, so its models regenerate).

The copy is imported, not installed: a `sitecustomize` on PYTHONPATH (outside the copy)
puts a finder first on sys.meta_path that maps axbeam, axbeam.derive, axbeam.runtime and
axbeam.generated to the copy's axbeam/, derive/, runtime/ and generated/ (the package-dir
mapping of pyproject.toml), ahead of the shared venv's editable install of the working
tree. It is checked before the study; subprocesses the tests start inherit it.

Before the mutants, a control run of every selected test on the unmutated copy must pass.
A test that fails (or errors) under a mutant catches it; the first failing test id is
recorded. A mutant that is not caught is a finding, not something to weaken.

Writes DIR/mutations.json ({"mutants": [{"id", "where", "description", "caught_by", ...}],
"caught": K, "total": N, ...}) and DIR/mutations.md (the table, also printed).

    python benchmarks/mutations.py --out out/mutations [--only ID,ID] [--no-control] [--keep] [--all]

--all runs every selected test of each mutant instead of stopping at the first failure
(slower; shows which mutants only one test sees).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent

T_DERIVE = "tests/test_derive.py"
T_ANCHORS = "tests/test_anchors.py"
T_RUNTIME = "tests/test_runtime.py"
T_MODES = "tests/test_modes.py"
T_GENERATED = "tests/test_generated.py"


def mhk(case: str) -> str:
    return f"{T_DERIVE}::test_M_h_k_against_quadrature[{case}]"


@dataclass(frozen=True)
class Mutant:
    id: str
    file: str            # path in the repository
    old: str             # exact text, must occur exactly once
    new: str
    description: str
    tests: tuple         # pytest node ids, run in this order with -x


MUTANTS = [
    # ---------------------------------------------------------------- a sign in each effect's terms
    Mutant("convection-sign", "derive/lagrangian.py",
           "w.d_eta().scale(U * c / l)", "w.d_eta().scale(-U * c / l)",
           "convection: v gets -U c/l w_eta instead of +U c/l w_eta",
           (mhk("cm2-convection"), f"{T_RUNTIME}::test_against_reference[paper-extension-material]")),
    Mutant("shape-rate-sign", "derive/lagrangian.py",
           "f.d_l_shapes().scale(a * U)", "f.d_l_shapes().scale(-a * U)",
           "shape_rate: D_t w gets -a U dpsi/dl xi",
           (mhk("cm2-shape_rate"), f"{T_RUNTIME}::test_against_reference[paper-retraction-material]")),
    Mutant("tip-mass-ke-sign", "derive/lagrangian.py",
           'T += P["M_L"] / 2 * vt.T * vt', 'T -= P["M_L"] / 2 * vt.T * vt',
           "tip_mass: kinetic energy of the tip mass' transverse velocity enters T with a minus",
           (mhk("cm2-tip_mass"), f"{T_DERIVE}::test_paper_closed_forms_with_tip_mass",
            f"{T_RUNTIME}::test_against_reference[paper-retraction]")),
    Mutant("rotary-inertia-sign", "derive/lagrangian.py",
           'T += P["J_L"] / 2 * rate.T * rate', 'T -= P["J_L"] / 2 * rate.T * rate',
           "rotary_inertia: J_L theta'^2/2 enters T with a minus",
           (mhk("cm2-rotary_inertia"), f"{T_ANCHORS}::test_rotary_inertia_frequencies[1.5]")),
    Mutant("gravity-sign", "derive/lagrangian.py",
           'V += P["g"] * P["rho_A"] * l * w.integral()', 'V -= P["g"] * P["rho_A"] * l * w.integral()',
           "gravity: the beam's weight potential with a minus",
           (mhk("cm2-gravity"), f"{T_ANCHORS}::test_static_sag_hermite_fe_is_exact[1.0]")),
    Mutant("damping-sign", "derive/lagrangian.py",
           'dissipation = P["kv"] * P["EI"]', 'dissipation = -P["kv"] * P["EI"]',
           "damping: Rayleigh function 𝒟 with a minus (force and D output consistently wrong)",
           (mhk("cm2-damping"), f"{T_ANCHORS}::test_damped_decay_modal_ratios[0.002]")),
    Mutant("damping-row-sign", "derive/lagrangian.py",
           "row_xi += gradient(dissipation, xid)", "row_xi -= gradient(dissipation, xid)",
           "damping: d𝒟/dxi' enters Lagrange's rows with a minus (D output still right)",
           (mhk("cm2-damping"), f"{T_ANCHORS}::test_damped_decay_modal_ratios[0.002]")),
    # ---------------------------------------------------------------- dropped tip terms
    Mutant("tip-mass-ke-dropped", "derive/lagrangian.py",
           '        T += P["M_L"] / 2 * vt.T * vt\n', "        pass  # mutant: tip-mass kinetic energy dropped\n",
           "tip_mass: transverse kinetic energy of the tip mass dropped",
           (mhk("cm2-tip_mass"), f"{T_DERIVE}::test_paper_closed_forms_with_tip_mass",
            f"{T_RUNTIME}::test_against_reference[paper-retraction]")),
    Mutant("tip-axial-mass-dropped", "derive/lagrangian.py",
           '+ (P["M_L"] if "tip_mass" in on else 0)', "+ 0",
           "tip_mass: M_L dropped from the rigid axial mass (M_L U^2/2)",
           (mhk("cm2-tip_mass"), f"{T_DERIVE}::test_paper_closed_forms_with_tip_mass")),
    Mutant("tip-weight-dropped", "derive/lagrangian.py",
           '            V += P["g"] * P["M_L"] * w.at_tip()\n', "            pass  # mutant: tip weight dropped\n",
           "gravity + tip_mass: the tip mass' weight potential g M_L w(1) dropped",
           (mhk("cm4-all"), f"{T_ANCHORS}::test_static_sag_hermite_fe_is_exact[1.0]")),
    Mutant("rotary-rate-dropped", "derive/lagrangian.py",
           "rate = D_t(w.d_eta().scale(1 / l)).at_tip()", "rate = D_t(w.d_eta()).scale(1 / l).at_tip()",
           "rotary_inertia: theta' = d/dt(w_eta(1)/l) loses the -U w_eta/l^2 term",
           (mhk("cm2-rotary_inertia"),)),
    # ---------------------------------------------------------------- Christoffel / time-derivative rule
    Mutant("ddt-atom-dropped", "derive/fields.py",
           "return U * atom_d_l(X, l_dependent)", "return sp.ZeroMatrix(*X.shape)",
           "d/dt rule: shape atoms held constant in time (U dA/dl dropped: Christoffel terms lost)",
           (mhk("cm4-paper"), f"{T_RUNTIME}::test_against_reference[paper-retraction]")),
    Mutant("ddt-scalar-dropped", "derive/fields.py",
           "lambda s: sp.diff(s, l) * U + sp.diff(s, U) * Udot", "lambda s: sp.diff(s, U) * Udot",
           "d/dt rule: scalar factors' l-dependence ignored (U ds/dl dropped)",
           (mhk("cm4-paper"), f"{T_RUNTIME}::test_against_reference[paper-retraction]")),
    # ---------------------------------------------------------------- emitted functions (derive/emit.py)
    Mutant("force-drops-Mrf-xidd", "derive/emit.py",
           "F_pre = M_UU * Udot + ca.mtimes(M_Ux, xidd) + r_U", "F_pre = M_UU * Udot + r_U",
           "prescribed axial force F loses M_rf xi'' (issue 14's example)",
           (f"{T_ANCHORS}::test_prescribed_force_and_energy_against_quadrature",
            f"{T_RUNTIME}::test_energy_balance_every_shipped_scene[paper-retraction]")),
    Mutant("power-drops-Mrf-xidd", "derive/emit.py",
           "[ode_p, F_pre, F_pre * U, 2 * Dis]", "[ode_p, F_pre, (M_UU * Udot + r_U) * U, 2 * Dis]",
           "W integrated wrong: the prescribed run's power F U without M_rf xi'' (F output right)",
           (f"{T_ANCHORS}::test_work_and_dissipation_against_their_integrands",
            f"{T_RUNTIME}::test_energy_balance_every_shipped_scene[paper-retraction]")),
    Mutant("dissipation-factor", "derive/emit.py",
           "[ode_p, F_pre, F_pre * U, 2 * Dis]", "[ode_p, F_pre, F_pre * U, Dis]",
           "D integrated wrong: prescribed run integrates 𝒟 instead of 2𝒟",
           (f"{T_ANCHORS}::test_work_and_dissipation_against_their_integrands",
            f"{T_RUNTIME}::test_energy_balance_every_shipped_scene[gravity-damping-inertia]")),
    Mutant("force-power-factor", "derive/emit.py",
           "power_f = F * U\n", "power_f = F * U * (1 + 1e-6)\n",
           "W integrated wrong: force-driven power F U scaled by 1 + 1e-6",
           (f"{T_ANCHORS}::test_force_driven_outputs",
            f"{T_RUNTIME}::test_energy_balance_every_shipped_scene[force-deployment]")),
    Mutant("force-jacobian", "derive/emit.py",
           "fixed = terms_at(qdd[1:], qdd[0], with_d=True)", "fixed = terms_at(ca.MX(n, 1), 0.0, with_d=True)",
           "force-driven Jacobian M^-1(dr/dx - dM/dx q'') loses the dM/dx q'' part",
           (f"{T_DERIVE}::test_rhs_jacobians_against_differences[cm4-paper]",)),
    # ---------------------------------------------------------------- runtime
    Mutant("table-scaled", "runtime/table.py",
           "    @property\n    def a(self) -> float:\n",
           "    def __post_init__(self):  # mutant\n"
           "        self.table = ChebTable(self.table.a, self.table.b, self.table.coefficients * (1 + 1e-6))\n\n"
           "    @property\n    def a(self) -> float:\n",
           "coefficient table: every Chebyshev coefficient of every table scaled by 1 + 1e-6",
           (f"{T_ANCHORS}::test_tip_output_is_the_basis_tip_times_xi",
            f"{T_RUNTIME}::test_against_reference[paper-retraction]")),
    Mutant("table-dl", "runtime/table.py",
           "dx_dl = 2 / ((sb - sa) * l)", "dx_dl = 1 / ((sb - sa) * l)",
           "force table: d coef/dl of the table (the force-driven Jacobian's dcoef) halved",
           (f"{T_RUNTIME}::test_energy_balance_every_shipped_scene[force-deployment]",
            f"{T_ANCHORS}::test_force_driven_outputs",
            f"{T_RUNTIME}::test_force_deployment_rigid_limit_and_vibration_scaling",
            f"{T_RUNTIME}::test_integrator_jacobian_against_differences[force-deployment]")),
    Mutant("tip-output-scaled", "runtime/simulate.py",
           'tip = _call(_mapped(m.key, m["tip"], len(t)), [q, coef]).ravel()',
           'tip = _call(_mapped(m.key, m["tip"], len(t)), [q, coef]).ravel() * 1.001',
           "reported tip deflection scaled by 1.001 (outputs)",
           (f"{T_ANCHORS}::test_tip_output_is_the_basis_tip_times_xi",
            f"{T_RUNTIME}::test_against_reference[paper-retraction]")),
    Mutant("F-output-scaled", "runtime/simulate.py",
           'F = _call(_mapped(m.key, m["force_prescribed"], len(t)), [U, Udot, xi.T, xid.T, coef]).ravel()',
           'F = _call(_mapped(m.key, m["force_prescribed"], len(t)), [U, Udot, xi.T, xid.T, coef]).ravel() * 1.001',
           "reported prescribed axial force F scaled by 1.001 (outputs)",
           (f"{T_ANCHORS}::test_prescribed_force_and_energy_against_quadrature",
            f"{T_RUNTIME}::test_against_reference[paper-retraction]")),
    # ---------------------------------------------------------------- mode bases
    Mutant("shape-dJ-dl", "axbeam/modes/eigen.py",
           "Jet(J, -3.0 * J / l, 12.0 * J / l ** 2)", "Jet(J, -2.0 * J / l, 12.0 * J / l ** 2)",
           "shape l-derivative: dJ/dl of J = J_L/(rho_A l^3) with factor 2 instead of 3 (d_l jet)",
           (f"{T_DERIVE}::test_basis_l_derivatives_the_routes_share", f"{T_MODES}::test_shape_l_derivatives_fd[0]")),
    Mutant("shape-d2M-dl2", "axbeam/modes/eigen.py",
           "Jet(M, -M / l, 2.0 * M / l ** 2)", "Jet(M, -M / l, M / l ** 2)",
           "shape l-derivative: d2M/dl2 of M = M_L/(rho_A l) loses its factor 2 (second d_l jet)",
           (f"{T_DERIVE}::test_basis_l_derivatives_the_routes_share", f"{T_MODES}::test_shape_l_derivatives_fd[0]")),
    Mutant("hermite-H4-sign", "axbeam/modes/hermite.py",
           "[0.0, 0.0, -h, h]]", "[0.0, 0.0, h, -h]]",
           "hermite-fe: local cubic of the right slope dof with its sign flipped (slope discontinuous at nodes)",
           (f"{T_ANCHORS}::test_hermite_fe_frequencies_converge_h4[0.7]",
            f"{T_ANCHORS}::test_static_sag_hermite_fe_is_exact[1.0]")),
    # ---------------------------------------------------------------- the model key
    Mutant("cache-key-names-only", "axbeam/spec.py",
           'h.update(path.name.encode() + b"\\0" + path.read_bytes() + b"\\0")',
           'h.update(path.name.encode() + b"\\0")',
           "model key: generator version hashes derive/*.py names, not their contents (stale models reused)",
           (f"{T_GENERATED}::test_model_key_covers_the_derivation_code",)),
]


SITECUSTOMIZE = '''\
"""Written by benchmarks/mutations.py: import axbeam from the study's copy, not the venv's editable install."""
import sys
from importlib.machinery import PathFinder
from importlib.util import spec_from_file_location
from pathlib import Path

COPY = Path({copy!r})
MAPPING = {{"axbeam": COPY / "axbeam", "axbeam.derive": COPY / "derive",
           "axbeam.runtime": COPY / "runtime", "axbeam.generated": COPY / "generated"}}


class _CopyFinder:
    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname in MAPPING:
            init = MAPPING[fullname] / "__init__.py"
            if init.exists():
                return spec_from_file_location(fullname, init)
            return None
        parent, _, child = fullname.rpartition(".")
        if parent in MAPPING:
            return PathFinder.find_spec(fullname, path=[str(MAPPING[parent])])
        return None

    @classmethod
    def invalidate_caches(cls):
        pass


sys.meta_path.insert(0, _CopyFinder)
'''

REPORT_PLUGIN = '''\
"""Written by benchmarks/mutations.py: record failing test ids (pytest -p mutation_report)."""
import json
import os

_FAILED = []


def _short(report):
    text = getattr(report, "longreprtext", "") or ""
    lines = [ln for ln in text.splitlines() if ln.startswith("E ")]
    return (lines[0][1:].strip() if lines else text.strip().splitlines()[-1] if text.strip() else "")[:300]


def pytest_runtest_logreport(report):
    if report.failed:
        _FAILED.append({"nodeid": report.nodeid, "when": report.when, "message": _short(report)})


def pytest_collectreport(report):
    if report.failed:
        _FAILED.append({"nodeid": report.nodeid, "when": "collect", "message": _short(report)})


def pytest_sessionfinish(session, exitstatus):
    with open(os.environ["MUTATION_REPORT"], "w") as f:
        json.dump({"failed": _FAILED, "exitstatus": int(exitstatus)}, f)
'''


def git(*args, **kw) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True, **kw).stdout


def make_copy(work: Path) -> tuple[Path, str]:
    """HEAD's committed files, unpacked into work/src (the working tree is never read or written)."""
    commit = git("rev-parse", "HEAD").strip()
    src = work / "src"
    src.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", commit],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    return src, commit


class Study:
    def __init__(self, work: Path, src: Path, timeout: float):
        self.work, self.src, self.timeout = work, src, timeout
        shim = work / "shim"
        shim.mkdir()
        (shim / "sitecustomize.py").write_text(SITECUSTOMIZE.format(copy=str(src)))
        (shim / "mutation_report.py").write_text(REPORT_PLUGIN)
        self.shim = shim

    def env(self, tag: str) -> dict:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(self.shim)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        env["AXBEAM_CACHE"] = str(self.work / f"cache-{tag}")
        env["PYTHONDONTWRITEBYTECODE"] = "1"       # no stale .pyc of a mutated file, ever
        env["MPLBACKEND"] = "Agg"
        env["MUTATION_REPORT"] = str(self.work / f"report-{tag}.json")
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(k, "1")                 # one core per run: the machine is shared
        return env

    def check_imports(self):
        """The copy, not the working tree, is what `import axbeam...` finds (also in subprocesses)."""
        code = ("import axbeam, axbeam.derive, axbeam.runtime, axbeam.generated, axbeam.modes, axbeam.spec; "
                "import importlib.util as u; print(axbeam.__file__, axbeam.derive.__file__, axbeam.runtime.__file__, "
                "u.find_spec('axbeam.generated').submodule_search_locations[0], axbeam.modes.__file__)")
        out = subprocess.run([sys.executable, "-c", code], cwd=self.src, env=self.env("imports"),
                             capture_output=True, text=True, check=True).stdout.split()
        bad = [p for p in out if not Path(p).resolve().is_relative_to(self.src.resolve())]
        if bad or len(out) != 5:
            raise SystemExit(f"mutations: imports do not come from the copy {self.src}: {out}")

    def pytest(self, tag: str, tests, stop_first: bool = True) -> dict:
        for cache in self.src.rglob("__pycache__"):
            shutil.rmtree(cache, ignore_errors=True)
        env = self.env(tag)
        cmd = [sys.executable, "-m", "pytest", "-q", *(["-x"] if stop_first else []), "-p", "no:cacheprovider",
               "-p", "mutation_report", f"--basetemp={self.work / f'pytest-{tag}'}", *tests]
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, cwd=self.src, env=env, capture_output=True, text=True, timeout=self.timeout)
            rc, output = proc.returncode, proc.stdout + proc.stderr
        except subprocess.TimeoutExpired as e:
            rc, output = None, (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
        seconds = time.perf_counter() - t0
        report_file = Path(env["MUTATION_REPORT"])
        report = json.loads(report_file.read_text()) if report_file.exists() else {"failed": []}
        report_file.unlink(missing_ok=True)
        shutil.rmtree(env["AXBEAM_CACHE"], ignore_errors=True)
        shutil.rmtree(self.work / f"pytest-{tag}", ignore_errors=True)
        return {"rc": rc, "seconds": seconds, "failed": report["failed"], "output": output}


def line_of(text: str, old: str) -> int:
    return text[:text.index(old)].count("\n") + 1


def check_targets(src: Path, mutants) -> dict:
    """Every target string occurs exactly once in its file (else stop: the code has moved)."""
    where, problems = {}, []
    for m in mutants:
        text = (src / m.file).read_text()
        count = text.count(m.old)
        if count != 1:
            problems.append(f"{m.id}: {m.file} contains the target {count} times (need exactly 1): {m.old!r}")
        else:
            where[m.id] = f"{m.file}:{line_of(text, m.old)}"
    if problems:
        raise SystemExit("mutations: the code has moved; update the mutants:\n  " + "\n  ".join(problems))
    return where


def run_mutant(study: Study, m: Mutant, stop_first: bool = True) -> dict:
    path = study.src / m.file
    original = path.read_bytes()
    stat = path.stat()
    try:
        path.write_text(original.decode().replace(m.old, m.new, 1))
        res = study.pytest(m.id, m.tests, stop_first=stop_first)
    finally:
        path.write_bytes(original)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert path.read_bytes() == original
    return res


def fmt_table(rows) -> str:
    out = ["| # | mutant | where | bug planted | caught by | s |", "|---|---|---|---|---|---|"]
    for i, r in enumerate(rows, 1):
        caught = f"`{r['caught_by']}`" if r["caught_by"] else f"**not caught**{' (' + r['note'] + ')' if r.get('note') else ''}"
        out.append(f"| {i} | {r['id']} | `{r['where']}` | {r['description']} | {caught} | {r['seconds']:.0f} |")
    return "\n".join(out)


def short_id(nodeid: str) -> str:
    return nodeid.removeprefix("tests/")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder for mutations.json and mutations.md")
    ap.add_argument("--only", help="comma-separated mutant ids (default: all)")
    ap.add_argument("--no-control", action="store_true", help="skip the control run on the unmutated copy")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copy (its path is printed)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per pytest run (default 600)")
    ap.add_argument("--all", action="store_true",
                    help="run every selected test of a mutant (no -x) and record all that fail")
    args = ap.parse_args()

    mutants = MUTANTS
    if args.only:
        wanted = args.only.split(",")
        unknown = set(wanted) - {m.id for m in MUTANTS}
        if unknown:
            ap.error(f"unknown mutants {sorted(unknown)}; known: {', '.join(m.id for m in MUTANTS)}")
        mutants = [m for m in MUTANTS if m.id in wanted]
    ids = [m.id for m in MUTANTS]
    assert len(ids) == len(set(ids)), "mutant ids must be unique"

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="axbeam-mutations-"))
    try:
        src, commit = make_copy(work)
        where = check_targets(src, mutants)
        study = Study(work, src, args.timeout)
        study.check_imports()
        print(f"mutations: HEAD {commit[:10]} copied to {src}; {len(mutants)} mutants", file=sys.stderr)

        control = None
        if not args.no_control:
            union = list(dict.fromkeys(t for m in mutants for t in m.tests))
            print(f"mutations: control run of the {len(union)} selected tests on the unmutated copy ...",
                  file=sys.stderr)
            res = study.pytest("control", union, stop_first=False)
            control = {"tests": union, "seconds": round(res["seconds"], 1), "passed": res["rc"] == 0}
            if res["rc"] != 0:
                print(res["output"][-4000:], file=sys.stderr)
                raise SystemExit(f"mutations: the control run failed (exit {res['rc']}): "
                                 f"{[f['nodeid'] for f in res['failed']]}; fix the tests before the study")

        rows = []
        bar = tqdm(mutants, desc="mutants", unit="mutant", file=sys.stderr)
        for m in bar:
            bar.set_postfix_str(m.id)
            res = run_mutant(study, m, stop_first=not args.all)
            first = res["failed"][0] if res["failed"] else None
            note = None
            if res["rc"] is None:
                note = f"timeout after {args.timeout:.0f} s"
            elif res["rc"] not in (0, 1) and not first:
                print(res["output"][-4000:], file=sys.stderr)
                raise SystemExit(f"mutations: pytest exited {res['rc']} for {m.id} without a failing test "
                                 "(a test id not found?)")
            row = {"id": m.id, "where": where[m.id], "description": m.description,
                   "caught_by": first["nodeid"] if first else None,
                   "failure": first["message"] if first else None,
                   "failed_tests": list(dict.fromkeys(f["nodeid"] for f in res["failed"])),
                   "tests": list(m.tests), "seconds": round(res["seconds"], 1)}
            if note:
                row["note"] = note
            rows.append(row)
            status = f"caught by {short_id(first['nodeid'])}" if first else "NOT CAUGHT"
            tqdm.write(f"{m.id:24s} {res['seconds']:6.1f} s  {status}", file=sys.stderr)

        total_s = time.perf_counter() - t_start
        caught = sum(r["caught_by"] is not None for r in rows)
        result = {"mutants": rows, "caught": caught, "total": len(rows), "commit": commit,
                  "seconds": round(total_s, 1), "control": control,
                  "command": "python benchmarks/mutations.py " + " ".join(sys.argv[1:])}
        (out / "mutations.json").write_text(json.dumps(result, indent=1) + "\n")
        table = fmt_table([r | {"caught_by": short_id(r["caught_by"]) if r["caught_by"] else None} for r in rows])
        summary = (f"{caught} of {len(rows)} mutants caught; HEAD {commit[:10]}; total {total_s / 60:.1f} min"
                   + (f" (control run {control['seconds']:.0f} s)" if control else ""))
        (out / "mutations.md").write_text(table + "\n\n" + summary + "\n")
        print(table)
        print()
        print(summary)
    finally:
        if args.keep:
            print(f"mutations: kept {work}", file=sys.stderr)
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
