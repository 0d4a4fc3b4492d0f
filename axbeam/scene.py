"""Scenes: load a TOML file (plus `--set KEY=VALUE` overrides), validate, resolve defaults.

Every problem with the input is a `SceneError` whose one-line message names the
key, the value received and what is allowed, e.g.
"`beam.EI` must be > 0 (got -250.0) in h2.toml". Every key, its default, unit and range:
docs/scenes.md, generated from KEY_DOCS below (`axbeam keys` prints the table).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy

from axbeam.errors import SceneError
from axbeam.expr import Expression, kinematics, parse_expression
from axbeam.spec import EFFECT_PARAMETER, EFFECTS  # one vocabulary: the model key and the scene share it
from axbeam.tables import INTERP, MAX_TABLE_BYTES, Tabulated, decode_text, load_tabulated, read_bounded

__all__ = [
    "Beam",
    "Modes",
    "Effects",
    "Damping",
    "Mpc",
    "Motion",
    "Initial",
    "Solver",
    "Time",
    "Scene",
    "load_scene",
    "scene_from_dict",
    "apply_overrides",
    "key_reference",
    "KEY_DOCS",
    "BASES",
    "AXIAL",
    "METHODS",
    "TRACKING",
    "EFFECTS",
]

BASES = ("clamped-mass", "clamped-free", "frozen", "hermite-fe")
AXIAL = ("prescribed", "force")
METHODS = ("auto", "exact", "cvodes-bdf", "cvodes-adams", "lsoda", "radau", "bdf", "dop853", "adiabatic")
TRACKING = ("table", "newton", "ode")
SECTIONS = ("tube", "rod", "rectangle")
# the dimensions each cross-section takes (beam.section), in the order the docs list them
SECTION_DIMENSIONS = {"tube": ("D", "wall"), "rod": ("D",), "rectangle": ("b", "h")}
HUB_MOTIONS = ("fixed", "prescribed", "torque")
DAMPING_MODELS = ("kelvin-voigt", "rayleigh")

# The keys a scene may hold: section -> key -> kind. Top-level strings use section "".
SCHEMA: dict[str, dict[str, str]] = {
    "": {"name": "str", "description": "str"},
    "beam": {
        "rho_A": "float",
        "EI": "float",
        "l0": "float",
        "M_L": "float",
        "J_L": "float",
        "kv": "float",
        "g": "float",
        "E": "float",
        "rho": "float",
        "section": "str",
        "D": "float",
        "wall": "float",
        "b": "float",
        "h": "float",
    },
    "damping": {"model": "str", "zeta": "floats", "alpha": "float", "kv": "float", "l_ref": "float"},
    "modes": {"basis": "str", "n": "int", "l_ref": "float", "tracking": "str"},
    "effects": {name: "bool" for name in EFFECTS},
    "motion": {
        "axial": "str",
        "l": "expr",
        "F": "expr",
        "l_init": "float",
        "U_init": "float",
        "F_table": "str",
        "F_interp": "str",
        "l_table": "str",
    },
    "hub": {
        "motion": "str",
        "theta": "expr",
        "torque": "expr",
        "torque_table": "str",
        "torque_interp": "str",
        "theta_init": "float",
        "omega_init": "float",
        "J_h": "float",
        "r_h": "float",
    },
    "initial": {"xi": "floats", "xidot": "floats", "V0": "float", "xi_basis": "str", "static": "bool"},
    "solver": {"method": "str", "rtol": "float", "atol": "float", "max_steps": "int"},
    "time": {"t_end": "float", "dt_out": "float"},
    "ocp": {
        "l_end": "float",
        "T": "float",
        "objective": "str",
        "F_max": "float",
        "U_max": "float",
        "tip_max": "float",
        "intervals": "int",
        "transcription": "str",
        "elements": "int",
        "hessian": "str",
        "F_rate_max": "float",
        "F_ends": "str",
        "theta_end": "float",
        "tau_max": "float",
    },
    "mpc": {"steps": "int", "plant_extra_modes": "int", "EI_error": "float", "M_L_error": "float", "measure": "str"},
}
OBJECTIVES = ("effort", "time", "vibration")
MAX_INTERVALS = 2000
TRANSCRIPTIONS = ("rk4-shooting", "collocation", "cvodes-shooting")
HESSIANS = ("exact", "limited-memory")
F_ENDS = ("free", "zero", "static")
MAX_ELEMENTS = 200  # collocation elements per control interval
MAX_MPC_STEPS = 2000  # re-solves of `axbeam mpc`
MEASURES = ("vibration", "deflection")  # mpc.measure
MAX_EXTRA_MODES = 16  # modes the mpc plant adds

# Resource limits: a scene beyond one is refused before any work (exit 2, one line naming the key,
# the value and the limit). Each is stated, with its reason, in docs/scenes.md (LIMITS below).
MAX_N = {"clamped-mass": 60, "clamped-free": 60, "frozen": 60, "hermite-fe": 512}
MAX_ROWS = 1_000_000  # output rows, t_end / dt_out + 1
MAX_VALUES = 50_000_000  # output rows × columns (3 n + 8)
MAX_SCENE_BYTES = 1_000_000  # scene file size
MAX_DEPTH = 8  # nesting of tables and arrays in a scene
MAX_INT = 2**63 - 1  # |integer literal|: TOML's 64-bit integers
MAX_STEPS = 10**9  # solver.max_steps
MIN_LENGTH = 1e-6  # every length a run visits is >= MIN_LENGTH * l0
MAX_TIP_RATIO = {"M": 1e6, "J": 1e8}  # M_L/(rho_A l), J_L/(rho_A l^3) at the run's shortest length (eigen bases)
BEAM_RANGE = (1e-30, 1e30)  # |beam number| (nonzero ones): products of a few stay far inside float64
MAX_SWEEP_POINTS = 10_000  # `axbeam sweep --grid`: runs (the product of the counts)
MAX_CHART_POINTS = 100_000  # `axbeam floquet --chart`: a count x Omega count (one monodromy each)
MAX_ACCURACY_VALUES = 64  # `axbeam accuracy --grid clamped-mass=...,hermite-fe=...`: values per family
MAX_LENGTHS = 2000  # `axbeam linearize --lengths` count: one mode computation each
MAX_DATA_BYTES = MAX_TABLE_BYTES  # `axbeam fit --data`: bytes (and at most MAX_TABLE_ROWS rows)


def _n(count: int) -> str:
    """10000 -> "10 000" (the docs' digit grouping)."""
    return f"{count:_}".replace("_", " ")


LIMITS = (
    (
        "`modes.n`",
        "≤ 60 for clamped-mass, clamped-free and frozen; ≤ 512 for hermite-fe",
        "generation time and memory grow with n (measured: clamped-mass n = 60 builds in ~3 s, hermite-fe "
        "n = 512 in ~9 s and 0.3 GB); eigenfunctions beyond mode 60 (cosh β ≈ 1e81) are untested",
    ),
    (
        "output rows",
        "t_end / dt_out + 1 ≤ 10⁶, and rows × (3 n + 8) columns ≤ 5 × 10⁷",
        "memory: the trajectory is held as float64 (≤ 0.4 GB) and written as CSV (a few GB at most)",
    ),
    (
        "scene file",
        "≤ 10⁶ bytes (1 MB)",
        "a scene is a few hundred bytes; a larger file is not a scene (and would be read whole into memory)",
    ),
    (
        "`motion.F_table`, `motion.l_table`",
        f"≤ {MAX_TABLE_BYTES // 10**6} MB and ≤ 10⁶ rows",
        "a million rows of two full-precision numbers are ~40 MB; the table is read whole into memory",
    ),
    (
        "lengths",
        "every length a run visits (`motion.l`, `motion.l_table`, `motion.l_init`, `modes.l_ref`, "
        "`ocp.l_end`, `--l`, `--lengths`) ≥ 10⁻⁶ l0",
        "the model carries l⁻³ (stiffness) and ω ∝ l⁻²: at 10⁻⁶ l0 the "
        "frequencies are 10¹² times those at l0, beyond any integration; below, an underflowing length (1e-300) "
        "makes the frequency equation NaN",
    ),
    (
        "tip ratios",
        "clamped-mass and frozen bases: M = M_L/(ρA l) ≤ 10⁶ and J = J_L/(ρA l³) ≤ 10⁸ at the run's "
        "shortest length (frozen: at l_ref)",
        "the roots of the frequency equation lose digits as the tip outweighs "
        "the beam (measured against 80-digit roots: relative error ≤ 6e-12 within the limits; 3e-11 at M = 10¹⁰, "
        "6e-10 at M = J = 10⁸, 3e-3 at M = 10²⁰)",
    ),
    (
        "beam numbers",
        "`beam.rho_A`, `beam.EI`, `beam.l0` in [10⁻³⁰, 10³⁰]; `beam.M_L`, `beam.J_L`, `beam.kv`, "
        "`beam.g`: 0 or of magnitude in [10⁻³⁰, 10³⁰]",
        "the model multiplies a few of them with powers of l: within 10^±30 every "
        "product stays far inside double precision (10^±308), beyond they overflow to inf or NaN",
    ),
    (
        "counts",
        f"`sweep --grid`: ≤ {_n(MAX_SWEEP_POINTS)} runs (the product of the counts); `floquet --chart`: "
        f"a count × Omega count ≤ {_n(MAX_CHART_POINTS)}; `accuracy --grid`: ≤ {MAX_ACCURACY_VALUES} values per "
        f"family; `linearize --lengths`: COUNT ≤ {_n(MAX_LENGTHS)}",
        "each point is a run, a monodromy "
        "integration or a mode computation (0.01–10 s); the grids are held in memory before the first one starts",
    ),
    (
        "`fit --data`",
        f"≤ {MAX_DATA_BYTES // 10**6} MB and ≤ 10⁶ rows",
        "as a table: the file is read whole into memory (a stream such as /dev/zero is cut at the limit)",
    ),
    (
        "nesting",
        f"tables and arrays ≤ {MAX_DEPTH} levels deep",
        "a scene needs 3 (section, key, list); deeper input would exhaust the parser's recursion",
    ),
    (
        "numbers",
        "integers within ±(2⁶³ − 1) (TOML's 64-bit range), floats finite; `solver.max_steps` ≤ 10⁹",
        "a larger integer is not a TOML integer and has no float; inf and nan are never a physical value",
    ),
)


@dataclass(frozen=True)
class KeyDoc:
    """One line of the scene reference (docs/scenes.md is generated from KEY_DOCS)."""

    default: str  # "required", a value, or a rule
    unit: str  # "-" for none
    allowed: str
    meaning: str


_EFFECT_MEANING = {
    "convection": "the velocity of a material point, with the convective U ∂w/∂s = (U/l) ∂w/∂η (c = 1); "
    "off: the velocity at a fixed point s, as the paper's eq. (15)",
    "shape_rate": "material velocity includes U ∂ψ/∂l ξ, the modes' change with l (a = 1); off: the paper's eq. (15)",
    "tip_mass": "the tip mass M_L in T (and in V under gravity)",
    "rotary_inertia": "the tip's rotary inertia J_L in T",
    "gravity": "the weight of beam and tip mass in V",
    "damping": "Kelvin-Voigt damping through the Rayleigh function 𝒟 (the stiffness-proportional part)",
    "mass_damping": "mass-proportional damping 𝒟_α = α T_rel, T_rel the kinetic energy of the motion relative "
    "to the joint (beam and tip body): the mass part of Rayleigh damping",
    "hub_rotation": "the rotating hub of [hub]: coordinates (θ, l, ξ), the rotation's inertial terms, "
    "gravity along −Y on the rotated beam (docs/model.md)",
    "axial_stress": "the axial foreshortening u_f = ½∫w_s² ds where it multiplies θ̇² (centripetal "
    "tension) and g sin θ (gravity along the beam); off: the linear model, which softens",
}
_EFFECT_SOURCE = {"kv": "beam.kv or damping.kv or damping.zeta", "alpha": "damping.alpha or damping.zeta"}
_EFFECT_KEY = {"kv": ("beam.kv", " (or damping.kv, damping.zeta)"), "alpha": ("damping.alpha", " (or damping.zeta)")}

# The scene reference: one entry per SCHEMA key (tests/integration/test_docs.py checks both ways, and that
# docs/scenes.md holds exactly `key_reference()`); write the entry when you add a key.
KEY_DOCS: dict[str, KeyDoc] = {
    "name": KeyDoc("the file's stem", "-", "any string", "the run's name (titles of plots and messages)"),
    "description": KeyDoc('""', "-", "any string", "free text, copied to summary.json"),
    "beam.rho_A": KeyDoc("required, or beam.rho and a section", "kg/m", "> 0", "mass per unit length ρA"),
    "beam.EI": KeyDoc("required, or beam.E and a section", "N m²", "> 0", "flexural rigidity EI"),
    "beam.E": KeyDoc(
        "not set",
        "Pa",
        "> 0; with beam.rho and beam.section, not with rho_A, EI",
        "Young's modulus: EI = E I of the section",
    ),
    "beam.rho": KeyDoc("not set", "kg/m³", "> 0; with beam.E and beam.section", "density: ρA = ρ A of the section"),
    "beam.section": KeyDoc(
        "not set",
        "-",
        " \\| ".join(SECTIONS),
        "cross-section: tube (beam.D, beam.wall), rod (beam.D), rectangle (beam.b, beam.h); gives "
        "A, I and the outer-fibre distance c of the sigma_root column",
    ),
    "beam.D": KeyDoc("required (tube, rod)", "m", "> 0", "outer diameter; c = D/2"),
    "beam.wall": KeyDoc(
        "required (tube)", "m", "(0, D/2)", "wall thickness: A = π(D² − d²)/4, I = π(D⁴ − d⁴)/64, d = D − 2 wall"
    ),
    "beam.b": KeyDoc("required (rectangle)", "m", "> 0", "width, normal to the plane of bending: A = b h"),
    "beam.h": KeyDoc("required (rectangle)", "m", "> 0", "height, in the plane of bending: I = b h³/12, c = h/2"),
    "beam.l0": KeyDoc("required", "m", "> 0", "total length l0 (outside plus inside the hub)"),
    "beam.M_L": KeyDoc("0", "kg", ">= 0", "tip mass M_L"),
    "beam.J_L": KeyDoc("0", "kg m²", ">= 0", "rotary inertia J_L of the tip body"),
    "beam.kv": KeyDoc("0", "s", ">= 0", "Kelvin-Voigt damping time kv (𝒟 = ½ kv EI/l³ ξ̇ᵀKξ̇)"),
    "beam.g": KeyDoc(
        "0",
        "m/s²",
        "any number",
        "gravity along −X, i.e. transverse to the beam: g > 0 pulls w towards negative values",
    ),
    "damping.model": KeyDoc(
        "rayleigh with damping.zeta or damping.alpha, else kelvin-voigt",
        "-",
        " \\| ".join(DAMPING_MODELS) + "; not with beam.kv",
        "kelvin-voigt: damping.kv only (as beam.kv); rayleigh: mass- and stiffness-proportional, "
        "ζ_i = α/(2ω_i) + kv ω_i/2 for each mode at a fixed length",
    ),
    "damping.zeta": KeyDoc(
        "not set",
        "-",
        "two numbers in [0, 1): [ζ1, ζ2], with ζ1 ω1/ω2 ≤ ζ2 ≤ ζ1 ω2/ω1 (so that α, kv ≥ 0); not with "
        "damping.alpha, damping.kv",
        "rayleigh: the damping ratios of modes 1 and 2 at damping.l_ref (of the beam with its tip body, "
        "whatever the basis); α and kv follow (summary.json `damping`)",
    ),
    "damping.alpha": KeyDoc(
        "0", "1/s", ">= 0; rayleigh only", "mass-proportional coefficient α (𝒟_α = α T_rel, effect mass_damping)"
    ),
    "damping.kv": KeyDoc("0", "s", ">= 0", "stiffness-proportional coefficient: the Kelvin-Voigt time kv (as beam.kv)"),
    "damping.l_ref": KeyDoc(
        "l0", "m", "(0, l0], ≥ 10⁻⁶ l0; with damping.zeta", "the length at which damping.zeta holds"
    ),
    "modes.basis": KeyDoc("required", "-", " \\| ".join(BASES), "the mode basis ψ_i(η; l) (docs/model.md)"),
    "modes.n": KeyDoc(
        "required",
        "-",
        "integer >= 1; even for hermite-fe (n = 2 × elements); ≤ 60 (≤ 512 for hermite-fe): see Limits",
        "number of modes",
    ),
    "modes.l_ref": KeyDoc(
        "l0", "m", "(0, l0], ≥ 10⁻⁶ l0", "reference length of the frozen basis (checked, unused, for the others)"
    ),
    "modes.tracking": KeyDoc(
        "table",
        "-",
        " \\| ".join(TRACKING),
        "how the beta_i output columns are "
        "computed: Chebyshev table of exact roots, Newton from the previous root, or "
        "the paper's dβ/dt (drifts); the equations always use exact roots",
    ),
    "effects.hub_rotation": KeyDoc(
        "true iff [hub] is given", "-", "true \\| false; true needs [hub]", _EFFECT_MEANING["hub_rotation"]
    ),
    "effects.axial_stress": KeyDoc(
        "true iff hub_rotation and the hub turns or g sin θ ≠ 0",
        "-",
        "true \\| false; true needs hub_rotation (off with a turning hub: a warning)",
        _EFFECT_MEANING["axial_stress"],
    ),
    "hub.motion": KeyDoc(
        "fixed",
        "-",
        " \\| ".join(HUB_MOTIONS),
        "fixed: θ constant (an inclined boom); prescribed: θ(t) given, the torque τ(t) computed; "
        "torque: τ(t) given, θ, θ̇ integrated",
    ),
    "hub.theta": KeyDoc(
        "0",
        "rad",
        "expression in t, twice differentiable; a constant for fixed",
        "the hub angle θ(t): 0 puts the beam along +X, π/2 stands it up against gravity (−Y), −π/2 hangs it",
    ),
    "hub.torque": KeyDoc("required (torque)", "N m", "expression in t", "the torque τ(t) on the hub"),
    "hub.torque_table": KeyDoc(
        "not set",
        "s, N m",
        "CSV file as motion.F_table's, with the header line `t,tau` (or a wider one naming tau: optimize's "
        "control.csv); not with hub.torque",
        "instead of hub.torque: the torque as a table, interpolated as hub.torque_interp says (data: a new "
        "table of the same size compiles nothing)",
    ),
    "hub.torque_interp": KeyDoc(
        "linear",
        "-",
        " \\| ".join(INTERP),
        "how hub.torque_table is read between rows: linear, or zoh (τ_k holds on [t_k, t_k+1))",
    ),
    "hub.theta_init": KeyDoc("0", "rad", "any number (torque only)", "θ(0) of a torque-driven hub"),
    "hub.omega_init": KeyDoc("0", "rad/s", "any number (torque only)", "θ̇(0) of a torque-driven hub"),
    "hub.J_h": KeyDoc("0", "kg m²", ">= 0", "the hub's rotary inertia J_h"),
    "hub.r_h": KeyDoc("0", "m", ">= 0", "radius of the joint's exit (the clamp) from the hub's axis"),
    **{
        f"effects.{name}": KeyDoc(
            "true"
            if name in ("convection", "shape_rate")
            else f"true iff {_EFFECT_SOURCE.get(EFFECT_PARAMETER[name], 'beam.' + EFFECT_PARAMETER[name])} ≠ 0",
            "-",
            "true \\| false"
            if name in ("convection", "shape_rate")
            else f"true \\| false; true needs "
            f"{_EFFECT_SOURCE.get(EFFECT_PARAMETER[name], 'beam.' + EFFECT_PARAMETER[name])} ≠ 0",
            _EFFECT_MEANING[name],
        )
        for name in EFFECTS
        if name in ("convection", "shape_rate") or name in EFFECT_PARAMETER
    },
    "motion.axial": KeyDoc(
        "required",
        "-",
        " \\| ".join(AXIAL),
        "prescribed: l(t) given, F(t) computed; force: F(t) given, l(t) integrated",
    ),
    "motion.l": KeyDoc(
        "required (prescribed)",
        "m",
        "expression in t, twice differentiable (a jump is "
        "refused), in (0, l0] and ≥ 10⁻⁶ l0 for t in [0, t_end] (checked on a grid and, by interval bounds, between "
        "its points; and again at the run's own times)",
        "the length outside the hub, l(t)",
    ),
    "motion.F": KeyDoc(
        "required (force)",
        "N",
        "expression in t, finite on [0, t_end]",
        "the axial force the joint applies, F(t) (positive pushes the beam out)",
    ),
    "motion.F_table": KeyDoc(
        "not set",
        "s, N",
        "CSV file (path relative to the scene file's folder) with "
        "the header line `t,F`, ≥ 2 rows, finite numbers, t strictly increasing, covering "
        "[0, t_end]; not with motion.F",
        "instead of motion.F: the force as a table, "
        "interpolated as motion.F_interp says (the table is data: a new table of the same "
        "size compiles nothing)",
    ),
    "motion.F_interp": KeyDoc(
        "linear",
        "-",
        " \\| ".join(INTERP),
        "how F_table is read between rows: linear, or zoh (F_k holds on [t_k, t_k+1))",
    ),
    "motion.l_table": KeyDoc(
        "not set",
        "s, m",
        "CSV file (path relative to the scene file's folder) with "
        "the header line `t,l`, ≥ 4 rows, t strictly increasing, covering [0, t_end], l in "
        "(0, l0]; not with motion.l",
        "instead of motion.l: the length as a table, "
        "interpolated by a C² cubic spline (not-a-knot); U and dU/dt are its exact "
        "derivatives",
    ),
    "motion.l_init": KeyDoc("required (force)", "m", "(0, l0], ≥ 10⁻⁶ l0", "l(0) of a force-driven run"),
    "motion.U_init": KeyDoc("0", "m/s", "any number", "U(0) = dl/dt at t = 0 of a force-driven run"),
    "initial.xi": KeyDoc(
        "zeros",
        "m",
        "list of at most n numbers (padded with zeros)",
        "modal coordinates ξ_i(0) (w = Σ ψ_i ξ_i, ∫ψ_i² dη = 1)",
    ),
    "initial.xidot": KeyDoc("zeros", "m/s", "list of at most n numbers (padded with zeros)", "modal velocities ξ̇_i(0)"),
    "initial.V0": KeyDoc(
        "not set",
        "J",
        ">= 0; not with a nonzero initial.xi",
        "instead of xi: mode 1 only, sized so that V(0) − V(ξ = 0) = V0",
    ),
    "initial.static": KeyDoc(
        "false",
        "-",
        "true \\| false; not with xi, xidot or V0",
        "start at rest in static equilibrium at l(0) (gravity and the tip weight "
        "balanced by the beam's stiffness): no spurious drop transient",
    ),
    "initial.xi_basis": KeyDoc(
        "modes.basis",
        "-",
        "clamped-mass \\| clamped-free \\| the run's basis (at l(0), the scene's tip)",
        "the basis in which initial.xi, initial.xidot and V0's mode 1 are given; "
        "another than modes.basis: projected onto the run's basis by the mass "
        "matrix (M a = ⟨ψ, w⟩ in T's inner product ρA l∫ψw dη + M_L ψ(1)w(1) "
        "+ J_L ψ'(1)w'(1)/l²), the same physical state for every basis",
    ),
    "solver.method": KeyDoc(
        "auto",
        "-",
        " \\| ".join(METHODS),
        "integrator; auto: exact at a fixed length, "
        "else cvodes-adams, or cvodes-bdf when damping makes the problem stiff, or adiabatic "
        "for an undamped prescribed motion on hermite-fe, or on an eigen basis when the fastest mode "
        "turns through more than 700 cycles per unit of ln l (a retraction to about a tenth of l0); adiabatic: "
        "prescribed motion only, steps not limited by the fastest mode (runtime/integrate/adiabatic.py)",
    ),
    "solver.rtol": KeyDoc("1e-8", "-", "> 0", "relative tolerance"),
    "solver.atol": KeyDoc("1e-10", "state units (m, m/s, J)", "> 0", "absolute tolerance"),
    "solver.max_steps": KeyDoc("100000", "-", "integer in [1, 1e9]", "most internal steps between two output times"),
    "time.t_end": KeyDoc("required", "s", "> 0", "end of the run (it starts at t = 0)"),
    "time.dt_out": KeyDoc(
        "t_end / 1000",
        "s",
        "(0, t_end], at most 1e6 rows (see Limits)",
        "spacing of the output times (rows of "
        "trajectory.csv); a warning says when it under-samples the highest excited mode",
    ),
    "ocp.l_end": KeyDoc(
        "required (optimize)",
        "m",
        "(0, l0], ≥ 10⁻⁶ l0, ≠ l(0)",
        "`axbeam optimize`: the length to "
        "reach, at rest in static equilibrium (it starts at rest in static equilibrium at l(0))",
    ),
    "ocp.T": KeyDoc(
        "required (optimize)", "s", "> 0", "duration of the move; the upper bound of it for objective = \"time\""
    ),
    "ocp.objective": KeyDoc(
        "effort",
        "-",
        " \\| ".join(OBJECTIVES),
        "effort: least ∫F² dt (with a torque-driven hub ∫(F/F_s)² + (τ/τ_s)² dt, F_s = ocp.F_max, "
        "τ_s = ocp.tau_max, each 1 when absent; the only objective it takes); time: least T "
        "(needs ocp.F_max); vibration: least ∫E_vib dt + 1e-6 ∫F² dt, E_vib the vibration "
        "energy ½ξ̇ᵀMξ̇ + ½(ξ − ξ_s(l))ᵀK(ξ − ξ_s(l))",
    ),
    "ocp.F_max": KeyDoc("none", "N", "> 0", "|F| ≤ F_max throughout"),
    "ocp.U_max": KeyDoc(
        "none", "m/s", "> 0", "|U| ≤ U_max throughout (nodes and every collocation or RK4 check point)"
    ),
    "ocp.tip_max": KeyDoc(
        "none", "m", "> 0", "|tip| ≤ tip_max throughout (nodes and every collocation or RK4 check point)"
    ),
    "ocp.intervals": KeyDoc(
        "20",
        "-",
        f"integer in [2, {MAX_INTERVALS}]",
        "control intervals (F constant on each, zero-order hold; with ocp.F_rate_max or "
        "ocp.F_ends ≠ free F is continuous, linear on each: control.csv says which)",
    ),
    "ocp.transcription": KeyDoc(
        "rk4-shooting (cvodes-shooting with a torque-driven hub, the only one it takes)",
        "-",
        " \\| ".join(TRANSCRIPTIONS),
        "collocation: Radau IIA (degree 3) elements, stiffness-safe, compiled and cached NLP; "
        "rk4-shooting: multiple shooting with RK4 steps at h·ω_max ≤ 0.5 (the earlier route); "
        "cvodes-shooting: multiple shooting, each interval integrated by CVODES (BDF, solver.rtol, "
        "solver.atol) with forward sensitivities, path limits at the interval nodes only",
    ),
    "ocp.elements": KeyDoc(
        "auto",
        "-",
        f"integer in [1, {MAX_ELEMENTS}]",
        "collocation elements per control interval; auto: h·ω_osc ≤ 1, ω_osc the highest mode "
        "that still oscillates (ζ = α/(2ω) + kv ω/2 < 1) over the move's lengths",
    ),
    "ocp.hessian": KeyDoc(
        "exact (collocation), limited-memory (cvodes-shooting)",
        "-",
        " \\| ".join(HESSIANS),
        "collocation, cvodes-shooting: IPOPT's Hessian (exact second derivatives or L-BFGS; "
        "exact under cvodes-shooting integrates second-order sensitivities)",
    ),
    "ocp.F_rate_max": KeyDoc("none", "N/s", "> 0", "|dF/dt| ≤ F_rate_max (F continuous, piecewise linear)"),
    "ocp.F_ends": KeyDoc(
        "free",
        "-",
        " \\| ".join(F_ENDS),
        "F(0) and F(T): free; zero; static = the force that holds the beam at rest at l(0) and "
        "ocp.l_end (F continuous, piecewise linear)",
    ),
    "ocp.theta_end": KeyDoc(
        "the start angle hub.theta_init",
        "rad",
        "any number; needs [hub] motion = \"torque\"",
        "a torque-driven hub's angle to reach, at rest (with ocp.l_end; cvodes-shooting, objective effort)",
    ),
    "ocp.tau_max": KeyDoc(
        "none", "N m", "> 0; needs [hub] motion = \"torque\"", "|τ| ≤ tau_max throughout (the hub's torque)"
    ),
    "mpc.steps": KeyDoc(
        "ocp.intervals",
        "—",
        f"integer in [1, {MAX_MPC_STEPS}]",
        "`axbeam mpc`: re-solves of the [ocp] problem, one every ocp.T / steps (a shrinking horizon to ocp.T)",
    ),
    "mpc.plant_extra_modes": KeyDoc(
        "4", "—", f"integer in [0, {MAX_EXTRA_MODES}]", "`axbeam mpc`'s plant: the scene's model at modes.n + this"
    ),
    "mpc.EI_error": KeyDoc(
        "0.05", "—", "(−1, 10]", "`axbeam mpc`'s plant: EI (or E) × (1 + EI_error), unknown to the controller"
    ),
    "mpc.M_L_error": KeyDoc(
        "0.1", "—", "(−1, 10]", "`axbeam mpc`'s plant: M_L × (1 + M_L_error), unknown to the controller"
    ),
    "mpc.measure": KeyDoc(
        "vibration",
        "—",
        "vibration | deflection",
        "`axbeam mpc`: what the controller reads of the plant's beam: its vibration about its own static "
        "sag (a calibrated sag) or its whole deflection (the controller then brings it to the model's sag)",
    ),
}


def key_reference() -> str:
    """The scene keys as a Markdown table (the block of docs/scenes.md between its `keys` markers;
    `axbeam keys` prints it)."""
    rows = ["| key | type | default | unit | allowed | meaning |", "|---|---|---|---|---|---|"]
    for section, keys in SCHEMA.items():
        for name, kind in keys.items():
            key = f"{section}.{name}" if section else name
            d = KEY_DOCS[key]
            rows.append(f"| `{key}` | {_KIND_TEXT[kind]} | {d.default} | {d.unit} | {d.allowed} | {d.meaning} |")
    rows += ["", "Limits (refused with exit status 2 and one line):", "", "| limit | allowed | why |", "|---|---|---|"]
    rows += [f"| {what} | {allowed} | {why} |" for what, allowed, why in LIMITS]
    return "\n".join(rows) + "\n"


_KIND_TEXT = {
    "str": "a string",
    "float": "a number",
    "int": "an integer",
    "bool": "a boolean (true/false)",
    "expr": "an expression string in t",
    "floats": "a list of numbers",
}
_MISSING = object()


@dataclass(frozen=True)
class Beam:
    rho_A: float
    EI: float
    l0: float
    M_L: float = 0.0
    J_L: float = 0.0
    kv: float = 0.0
    g: float = 0.0
    section: "Section | None" = None  # given by material and cross-section instead of rho_A, EI
    alpha: float = 0.0  # mass-proportional damping [1/s] ([damping] alpha); 0 with damping.zeta

    @property
    def c(self) -> float | None:
        """Outer-fibre distance [m] (None when rho_A and EI were given directly)."""
        return None if self.section is None else self.section.c

    @property
    def I(self) -> float | None:  # noqa: E743 (the second moment of area is I)
        """Second moment of area [m⁴] (None when rho_A and EI were given directly)."""
        return None if self.section is None else self.section.I

    def keys(self) -> dict:
        """The beam's scene keys as given: rho_A and EI, or the material and section they come from."""
        out = {k: v for k, v in vars(self).items() if k not in ("section", "alpha")}
        if self.section is not None:
            del out["rho_A"], out["EI"]
            out.update(self.section.keys())
        return out


@dataclass(frozen=True)
class Section:
    """A beam's material and cross-section (beam.E, beam.rho, beam.section and its dimensions)."""

    E: float
    rho: float
    shape: str
    D: float | None = None
    wall: float | None = None
    b: float | None = None
    h: float | None = None

    def _dim(self, name: str) -> float:
        """A dimension this shape takes (SECTION_DIMENSIONS; the validator made sure it is given)."""
        value = getattr(self, name)
        assert value is not None, f"beam.section = {self.shape!r} has no beam.{name}"
        return value

    def _bore(self) -> float:
        """The inner diameter d of a tube (0 for a rod)."""
        return self._dim("D") - 2 * self._dim("wall") if self.shape == "tube" else 0.0

    @property
    def A(self) -> float:
        """Cross-section area [m²]."""
        if self.shape == "rectangle":
            return self._dim("b") * self._dim("h")
        return math.pi * (self._dim("D") ** 2 - self._bore() ** 2) / 4

    @property
    def I(self) -> float:  # noqa: E743
        """Second moment of area about the bending axis [m⁴]."""
        if self.shape == "rectangle":
            return self._dim("b") * self._dim("h") ** 3 / 12
        return math.pi * (self._dim("D") ** 4 - self._bore() ** 4) / 64

    @property
    def c(self) -> float:
        """Distance from the neutral axis to the outer fibre [m]."""
        return self._dim("h") / 2 if self.shape == "rectangle" else self._dim("D") / 2

    def keys(self) -> dict:
        return {
            "E": self.E,
            "rho": self.rho,
            "section": self.shape,
            **{k: getattr(self, k) for k in SECTION_DIMENSIONS[self.shape]},
        }


@dataclass(frozen=True)
class Damping:
    """The [damping] table: Kelvin-Voigt or Rayleigh damping, by coefficients or by two mode ratios.

    With zeta the coefficients depend on the beam's frequencies ω1, ω2 at l_ref, which the modes
    stage computes: `axbeam.models.damping_parameters(scene)` gives (α, kv) for every scene."""

    model: str
    zeta: tuple[float, float] | None = None
    alpha: float = 0.0
    kv: float = 0.0
    l_ref: float | None = None  # with zeta (default l0)

    def coefficients(self, omega1: float, omega2: float) -> tuple[float, float]:
        """(α, kv) for which ζ_i = α/(2ω_i) + kv ω_i/2 meets zeta at ω1, ω2 (or the given ones);
        a SceneError when zeta needs a negative coefficient (energy fed into the beam)."""
        if self.zeta is None:
            return self.alpha, self.kv
        z1, z2 = self.zeta
        w1, w2 = omega1, omega2
        alpha = 2 * w1 * w2 * (z1 * w2 - z2 * w1) / (w2**2 - w1**2)
        kv = 2 * (z2 * w2 - z1 * w1) / (w2**2 - w1**2)
        if alpha < 0 or kv < 0:
            raise SceneError(
                f"`damping.zeta` = [{z1!r}, {z2!r}] needs {'α' if alpha < 0 else 'kv'} < 0 (energy fed into the "
                f"beam): with ω2/ω1 = {w2 / w1:.6g} at l_ref = {self.l_ref!r} m, ζ2 must be in "
                f"[{z1 * w1 / w2:.6g}, {z1 * w2 / w1:.6g}]"
            )
        return alpha, kv

    def keys(self) -> dict:
        out: dict = {"model": self.model}
        if self.zeta is not None:
            out.update(zeta=list(self.zeta), l_ref=self.l_ref)
        else:
            out.update({"kv": self.kv, **({"alpha": self.alpha} if self.model == "rayleigh" else {})})
        return out


@dataclass(frozen=True)
class Modes:
    basis: str
    n: int
    l_ref: float | None
    tracking: str = "table"


@dataclass(frozen=True)
class Effects:
    convection: bool
    shape_rate: bool
    tip_mass: bool
    rotary_inertia: bool
    gravity: bool
    damping: bool
    mass_damping: bool = False
    hub_rotation: bool = False
    axial_stress: bool = False

    def enabled(self) -> tuple[str, ...]:
        """Names of the effects that are on, in declaration order."""
        return tuple(name for name in EFFECTS if getattr(self, name))


@dataclass(frozen=True)
class Motion:
    axial: str
    l: Expression | None
    F: Expression | None
    l_init: float | None
    U_init: float


@dataclass(frozen=True)
class Hub:
    """The [hub] table: a hub turning by theta about the normal to the plane of motion."""

    motion: str  # fixed | prescribed | torque
    theta: Expression | None  # fixed, prescribed
    torque: Expression | None  # torque
    theta_init: float
    omega_init: float
    J_h: float
    r_h: float

    def _expr(self, name: str) -> Expression:
        """hub.theta or hub.torque, whichever the motion uses (the validator made sure it is set)."""
        value = getattr(self, name)
        assert value is not None, f"hub.motion = {self.motion!r} has no hub.{name}"
        return value

    @property
    def angle0(self) -> float:
        """θ(0) [rad]."""
        return self.theta_init if self.motion == "torque" else float(self._expr("theta")(0.0))

    def keys(self) -> dict:
        out: dict = {"motion": self.motion, "J_h": self.J_h, "r_h": self.r_h}
        if self.motion == "torque":
            out.update(_table_keys("torque", self._expr("torque"), "torque_interp"))
            out.update(theta_init=self.theta_init, omega_init=self.omega_init)
        else:
            out.update(theta=self._expr("theta").text)
        return out


@dataclass(frozen=True)
class Initial:
    xi: tuple[float, ...]
    xidot: tuple[float, ...]
    V0: float | None
    xi_basis: str | None = None  # None: the run's own basis
    static: bool = False  # start at rest in static equilibrium at l(0)


@dataclass(frozen=True)
class Solver:
    method: str
    rtol: float
    atol: float
    max_steps: int = 100000


@dataclass(frozen=True)
class Time:
    t_end: float
    dt_out: float


@dataclass(frozen=True)
class Ocp:
    """The [ocp] table of `axbeam optimize` (runtime/control/optimize.py); None limits are absent."""

    l_end: float
    T: float
    objective: str = "effort"
    F_max: float | None = None
    U_max: float | None = None
    tip_max: float | None = None
    intervals: int = 20
    transcription: str = "rk4-shooting"
    elements: int | None = None  # None: from the accuracy rule
    hessian: str = "exact"
    F_rate_max: float | None = None
    F_ends: str = "free"
    theta_end: float | None = None  # None: the start angle (a torque-driven hub only)
    tau_max: float | None = None


@dataclass(frozen=True)
class Mpc:
    """The [mpc] table of `axbeam mpc` (runtime/control/mpc.py): the loop and its plant."""

    steps: int | None = None  # None: ocp.intervals
    plant_extra_modes: int = 4
    EI_error: float = 0.05
    M_L_error: float = 0.1
    measure: str = "vibration"


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    beam: Beam
    modes: Modes
    effects: Effects
    motion: Motion
    initial: Initial
    solver: Solver
    time: Time
    source: str
    ocp: Ocp | None = None  # the [ocp] table, if the scene has one
    damping: Damping | None = None  # the [damping] table, if the scene has one (beam.kv alone: None)
    hub: Hub | None = None  # the [hub] table, if the scene has one
    mpc: Mpc = Mpc()  # the [mpc] table (its defaults without one)
    # The input as given (before defaults), so that replace() re-derives defaults.
    _data: dict = field(default_factory=dict, compare=False, hash=False, repr=False)

    def to_dict(self) -> dict:
        """The scene as resolved, defaults filled in; JSON-serialisable (expressions as text).

        `scene_from_dict(scene.to_dict())` gives the scene back (None means "not set").
        """
        m = self.motion
        return {
            "name": self.name,
            "description": self.description,
            "beam": {k: v for k, v in self.beam.keys().items() if self.damping is None or k != "kv"},
            **({"damping": self.damping.keys()} if self.damping is not None else {}),
            "modes": vars(self.modes).copy(),
            "effects": vars(self.effects).copy(),
            "motion": (
                {"axial": m.axial, **_table_keys("l", m.l, None)}
                if m.axial == "prescribed"
                else {"axial": m.axial, **_table_keys("F", m.F, "F_interp"), "l_init": m.l_init, "U_init": m.U_init}
            ),
            "initial": {
                "xi": list(self.initial.xi),
                "xidot": list(self.initial.xidot),
                "V0": self.initial.V0,
                "xi_basis": self.initial.xi_basis,
                "static": self.initial.static,
            },
            "solver": vars(self.solver).copy(),
            "time": vars(self.time).copy(),
            **({"ocp": vars(self.ocp).copy()} if self.ocp is not None else {}),
            **({"hub": self.hub.keys()} if self.hub is not None else {}),
            **({"mpc": vars(self.mpc).copy()} if "mpc" in self._data else {}),
            "source": self.source,
        }

    def replace(self, **dotted: Any) -> "Scene":
        """A new, re-validated scene with keys replaced: `scene.replace(**{"modes.n": 8})`."""
        data = copy.deepcopy(self._data)
        for key, value in dotted.items():
            _set_dotted(data, key, value, where=f"replace({key}=...)")
        return scene_from_dict(data, self.source)


def _override_items(overrides) -> list[tuple[str, Any, str]]:
    """(key, value, where) of overrides given as "KEY=VALUE" strings or as a {key: value} dict.

    Strings (in either form) are read as the key's type, as on the command line; other dict
    values are taken as they are (and type-checked by the validation)."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        overrides = [overrides]
    if not isinstance(overrides, (Mapping, list, tuple)):
        raise SceneError(
            f"overrides must be a dict {{key: value}} or a list of \"KEY=VALUE\" strings "
            f"(got {_short(overrides)} of type {type(overrides).__name__})"
        )
    items = []
    if isinstance(overrides, Mapping):
        for key, value in overrides.items():
            if isinstance(value, str):
                key, value = _parse_override(f"{key}={value}")
            else:
                _split_key(str(key), f"overrides {{{key!r}: ...}}")
            items.append((key, value, f"overrides {{{key!r}: {_short(value)}}}"))
        return items
    for item in overrides:
        if not isinstance(item, str):
            raise SceneError(f"overrides must be \"KEY=VALUE\" strings or a dict (got {_clip(repr(item))})")
        key, value = _parse_override(item)
        items.append((key, value, f"--set {_clip(item)}"))
    return items


def apply_overrides(scene: Scene, overrides=None, extra: Mapping | None = None) -> Scene:
    """scene with overrides (dict or "KEY=VALUE" list) and then `extra` {key: value} applied,
    re-validated; the same scene when there are none."""
    items = _override_items(overrides) + [
        (k, v, f"simulate({k.rpartition('.')[2]}={v!r})") for k, v in (extra or {}).items()
    ]
    if not items:
        return scene
    data = copy.deepcopy(scene._data)
    for key, value, where in items:
        _set_dotted(data, key, value, where=where)
    return _build(data, scene.source, {key: where for key, value, where in items})


def load_scene(path, overrides: Sequence[str] | Mapping | None = ()) -> Scene:
    """Read a scene file and apply overrides: a list of "KEY=VALUE" strings (as `--set`, values
    read as the key's type) or a dict {"modes.n": 8, "solver.rtol": 1e-10}."""
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise SceneError(f"a scene must be a path or a Scene (got {_short(path)} of type {type(path).__name__})")
    path = Path(os.fsdecode(path))
    try:
        raw = read_bounded(path, MAX_SCENE_BYTES, f"scene file {path}")  # never more: /dev/zero, a huge file
        if len(raw) > MAX_SCENE_BYTES:
            raise SceneError(
                f"scene file {path} is larger than {MAX_SCENE_BYTES} bytes (1 MB), the most "
                f"a scene may be (see docs/scenes.md, Limits)"
            )
        text = decode_text(raw)  # a leading BOM is dropped; NUL bytes are binary
    except FileNotFoundError:
        raise SceneError(f"scene file not found: {path}") from None
    except UnicodeDecodeError:  # the codec's message quotes a byte of the file: not shown
        raise SceneError(f"scene file {path} is not a UTF-8 text file (a TOML scene, docs/scenes.md)") from None
    except OSError as exc:
        raise SceneError(f"cannot read scene file {path}: {exc.strerror or type(exc).__name__}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # the position only: tomllib's reasons can quote the file's text (a key, a character)
        at = __import__("re").search(r"\(at (line \d+, column \d+|end of document)\)", str(exc))
        raise SceneError(
            f"{path.name} is not valid TOML ({at.group(1) if at else 'a syntax error'}; "
            f"scene files: docs/scenes.md): {path}"
        ) from None
    except RecursionError:
        raise SceneError(
            f"{path.name} nests tables or arrays too deeply; at most {MAX_DEPTH} levels are allowed"
        ) from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise SceneError(
            f"{path.name}: a number is out of range ({exc}); integers must be within ±(2**63 - 1)"
        ) from None
    _check_depth(data, path.name)
    set_from: dict[str, str] = {}
    for key, value, where in _override_items(overrides):
        _set_dotted(data, key, value, where=where)
        set_from[key] = where
    return _build(data, str(path), set_from)


def scene_from_dict(data: Mapping, source: str = "<dict>") -> Scene:
    """Validate a scene given as nested dicts (TOML layout); None values count as missing.

    A top-level "source" (as written by `Scene.to_dict`) is ignored.
    """
    _check_depth(data, source)
    data = copy.deepcopy(dict(data))
    data.pop("source", None)
    return _build(data, source, {})


def _check_depth(data, where: str) -> None:
    """Refuse tables and arrays nested deeper than MAX_DEPTH (iteratively: no recursion to exhaust)."""
    stack = [(data, 0, "")]
    while stack:
        value, depth, key = stack.pop()
        if isinstance(value, Mapping):
            children = [(v, f"{key}.{k}" if key else str(k)) for k, v in value.items()]
        elif isinstance(value, (list, tuple)):
            children = [(v, f"{key}[{i}]") for i, v in enumerate(value)]
        else:
            continue
        if depth >= MAX_DEPTH:
            raise SceneError(
                f"`{key.split('.')[0].split('[')[0]}` nests tables or arrays more than "
                f"{MAX_DEPTH} levels deep (at `{key[:80]}`); at most {MAX_DEPTH} are allowed in {where}"
            )
        stack.extend((v, depth + 1, k) for v, k in children)


# ----------------------------------------------------------------------------- overrides


def _split_key(key: str, where: str) -> tuple[str, str]:
    section, _, name = key.rpartition(".")
    if section not in SCHEMA or name not in SCHEMA[section]:
        if section in SCHEMA:  # a known section: its keys
            known = ", ".join(f"{section}.{k}" if section else k for k in SCHEMA[section])
        else:  # the top-level keys and the sections (`axbeam keys` lists every key)
            known = ", ".join([*SCHEMA[""], *(f"[{s}]" for s in SCHEMA if s)]) + " (`axbeam keys` lists every key)"
        raise SceneError(f"unknown key `{key}` in {where}; allowed: {known}")
    return section, name


def _parse_override(item: str) -> tuple[str, Any]:
    key, eq, raw = item.partition("=")
    key, raw = key.strip(), raw.strip()
    if not eq or not key:
        raise SceneError(f"--set expects KEY=VALUE (got {_clip(repr(item))})")
    section, name = _split_key(key, f"--set {_clip(item)}")
    kind = SCHEMA[section][name]
    if kind in ("str", "expr"):
        if len(raw) >= 2 and raw[0] == raw[-1] and raw[0] in "\"'":
            raw = raw[1:-1]
        return key, raw
    if kind == "bool":
        return key, {"true": True, "false": False}.get(raw.lower(), raw)
    if kind == "floats":
        try:
            value = tomllib.loads(f"v = {raw if raw.startswith('[') else '[' + raw + ']'}")["v"]
        except (tomllib.TOMLDecodeError, ValueError, RecursionError):
            return key, raw  # reported as a wrong type by the validation
        return key, value
    try:  # int / float
        return key, int(raw) if kind == "int" else float(raw)
    except ValueError:
        return key, raw


def _set_dotted(data: dict, key: str, value: Any, where: str) -> None:
    section, name = _split_key(key, where)
    target = data
    if section:
        target = data.setdefault(section, {})
        if not isinstance(target, dict):
            raise SceneError(f"`{section}` must be a table (got {target!r}) in {where}")
    target[name] = value


# ----------------------------------------------------------------------------- validation


class _Reader:
    """Typed access to the input with messages that say where a value came from."""

    def __init__(self, data: dict, source: str, set_from: Mapping[str, str]):
        self.source, self.set_from = source, set_from
        self.file = Path(source).name if source != "<dict>" else source
        for key, value in data.items():
            if key not in SCHEMA[""] and (key not in SCHEMA or not key):
                self.fail(key, f"unknown key `{key}`; allowed: {', '.join(k for k in [*SCHEMA[''], *SCHEMA] if k)}")
            if key in SCHEMA and key and not isinstance(value, dict):
                self.fail(key, f"`{key}` must be a table (got {_short(value)})")
        for section, table in data.items():
            if section in SCHEMA and section:
                for key in table:
                    if key not in SCHEMA[section]:
                        self.fail(
                            f"{section}.{key}",
                            f"unknown key `{section}.{key}`; allowed in [{section}]: {', '.join(SCHEMA[section])}",
                        )
        self.data = data

    def where(self, key: str) -> str:
        return self.set_from.get(key, self.file)  # "--set K=V", "overrides {...}" or the file

    def fail(self, key: str, message: str):
        raise SceneError(f"{message} in {self.where(key)}")

    def has(self, key: str) -> bool:
        return self._raw(key) is not _MISSING

    def _raw(self, key: str):
        section, _, name = key.rpartition(".")
        table = self.data.get(section, {}) if section else self.data
        value = table.get(name, _MISSING)
        return _MISSING if value is None else value

    def get(self, key: str, default: Any = _MISSING) -> Any:
        """The value of `key`, type-checked against the schema; `default` when absent."""
        value = self._raw(key)
        if value is _MISSING:
            if default is _MISSING:
                self.fail(key, f"`{key}` is required (missing)")
            return default
        section, _, name = key.rpartition(".")
        kind = SCHEMA[section][name]
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if isinstance(v, int) and not isinstance(v, bool) and abs(v) > MAX_INT:
                digits = len(str(abs(v))) if abs(v) < 10**4000 else "over 4000"
                self.fail(key, f"`{key}` must be within ±(2**63 - 1) (got an integer of {digits} digits)")
        bad = f"`{key}` must be {_KIND_TEXT[kind]} (got {_short(value)}"
        if kind == "str" and not isinstance(value, str):
            self.fail(key, bad + ")")
        if kind == "bool" and not isinstance(value, bool):
            self.fail(key, bad + f" of type {type(value).__name__})")
        if kind == "int" and (isinstance(value, bool) or not isinstance(value, int)):
            self.fail(key, bad + ")")
        if kind == "float":
            value = self._number(key, value, bad + ")")
        if kind == "floats":
            if not isinstance(value, (list, tuple)):
                self.fail(key, bad + ")")
            value = tuple(self._number(key, v, bad + ")") for v in value)
        if kind == "expr":
            try:
                value = parse_expression(value, key)
            except SceneError as exc:
                self.fail(key, str(exc))
        return value

    def _number(self, key: str, value, message: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, message)
        value = float(value)
        if not math.isfinite(value):
            self.fail(key, f"`{key}` must be finite (got {value!r})")
        return value

    def choice(self, key: str, allowed: Sequence[str], default: Any = _MISSING) -> str:
        value = self.get(key, default)
        if value not in allowed:
            self.fail(key, f"`{key}` must be one of {' | '.join(allowed)} (got {value!r})")
        return value

    def positive(self, key: str, default: Any = _MISSING) -> float:
        value = self.get(key, default)
        if not value > 0:
            self.fail(key, f"`{key}` must be > 0 (got {value!r})")
        return value

    def nonnegative(self, key: str, default: Any = 0.0) -> float:
        value = self.get(key, default)
        if value < 0:
            self.fail(key, f"`{key}` must be >= 0 (got {value!r})")
        return value

    def in_length_range(self, key: str, l0: float, default: Any = _MISSING) -> float:
        value = self.get(key, default)
        if value is not None:
            message = length_problem(value, l0, key)
            if message:
                self.fail(key, message)
        return value


def length_problem(value, l0: float, key: str) -> str | None:
    """Why `value` is not a length a run may visit (the message names key, value and the range), or None:
    in (0, l0] and >= MIN_LENGTH * l0 (docs/scenes.md, Limits)."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= l0):
        return f"`{key}` must be in (0, l0] = (0, {l0!r}] (got {value!r})"
    if value < MIN_LENGTH * l0:
        return (
            f"`{key}` must be >= 1e-6 l0 = {MIN_LENGTH * l0:.6g} m, the shortest length a run may visit "
            f"(got {value!r}; docs/scenes.md, Limits)"
        )
    return None


def check_length(value, scene: "Scene", key: str) -> float:
    """value, a length for `scene` (`modes --l`, `linearize --l`, ...): in (0, l0], >= 1e-6 l0, and
    within the tip-ratio limits of the scene's basis; else a SceneError naming key."""
    message = length_problem(value, scene.beam.l0, key)
    if message:
        raise SceneError(message)
    message = tip_ratio_problem(scene.beam, scene.modes, scene.effects, float(value), key)
    if message:
        raise SceneError(message)
    return float(value)


def tip_ratio_problem(beam: "Beam", modes: "Modes", effects: "Effects", l_min: float, key: str) -> str | None:
    """Why the tip ratios M = M_L/(rho_A l), J = J_L/(rho_A l^3) of an eigen basis at the shortest
    length l_min (frozen: at l_ref) are beyond MAX_TIP_RATIO (the roots lose digits), or None."""
    if modes.basis not in ("clamped-mass", "frozen"):
        return None
    l, at = (modes.l_ref, "modes.l_ref") if modes.basis == "frozen" and modes.l_ref is not None else (l_min, key)
    M_L = beam.M_L if effects.tip_mass else 0.0
    J_L = beam.J_L if effects.rotary_inertia else 0.0
    for name, value, formula in (
        ("M", M_L / (beam.rho_A * l), "beam.M_L/(beam.rho_A l)"),
        ("J", J_L / (beam.rho_A * l**3), "beam.J_L/(beam.rho_A l^3)"),
    ):
        if not value <= MAX_TIP_RATIO[name]:
            return (
                f"the tip ratio {name} = {formula} = {value:.3g} at l = {l:.6g} m ({at}) must be <= "
                f"{MAX_TIP_RATIO[name]:.0e} for basis {modes.basis}: beyond, the roots of the frequency "
                f"equation lose digits (beam.M_L = {beam.M_L!r}, beam.J_L = {beam.J_L!r}, beam.rho_A = "
                f"{beam.rho_A!r}; docs/scenes.md, Limits)"
            )
    return None


def _clip(text: str, most: int = 100) -> str:
    """text, cut to `most` characters for a message (saying how long it was)."""
    return text if len(text) <= most else text[: most - 20] + f"... ({len(text)} characters)"


def _short(value) -> str:
    """repr of a value for a message, at most 80 characters."""
    try:
        text = repr(value)
    except ValueError:  # an integer of more than 4300 digits
        return "an integer of over 4300 digits"
    return text if len(text) <= 80 else text[:60] + f"... ({len(text)} characters)"


def _section(r: _Reader) -> Section | None:
    """The material and cross-section, if the scene gives them (then not rho_A or EI)."""
    keys = ("E", "rho", "section", "D", "wall", "b", "h")
    given = [k for k in keys if r.has(f"beam.{k}")]
    if not given:
        return None
    for direct in ("rho_A", "EI"):
        if r.has(f"beam.{direct}"):
            r.fail(
                f"beam.{direct}",
                f"`beam.{direct}` and `beam.{given[0]}` are both given: give rho_A and EI, or "
                f"beam.E, beam.rho and beam.section with its dimensions (not both)",
            )
    shape = r.choice("beam.section", SECTIONS)
    wanted = SECTION_DIMENSIONS[shape]
    for k in ("D", "wall", "b", "h"):
        if k not in wanted and r.has(f"beam.{k}"):
            r.fail(
                f"beam.{k}",
                f"`beam.{k}` does not apply to beam.section = {shape!r} (it takes "
                f"{', '.join('beam.' + w for w in wanted)})",
            )
    dims = {k: r.positive(f"beam.{k}") for k in wanted}
    if shape == "tube" and not dims["wall"] < dims["D"] / 2:
        r.fail(
            "beam.wall",
            f"`beam.wall` must be less than beam.D/2 = {dims['D'] / 2!r} m (got {dims['wall']!r}; "
            f"a solid section is beam.section = \"rod\")",
        )
    return Section(E=r.positive("beam.E"), rho=r.positive("beam.rho"), shape=shape, **dims)


def _build(data: dict, source: str, set_from: Mapping[str, str]) -> Scene:
    r = _Reader(data, source, set_from)

    section = _section(r)
    beam = Beam(
        rho_A=section.rho * section.A if section else r.positive("beam.rho_A"),
        EI=section.E * section.I if section else r.positive("beam.EI"),
        section=section,
        l0=r.positive("beam.l0"),
        M_L=r.nonnegative("beam.M_L"),
        J_L=r.nonnegative("beam.J_L"),
        kv=r.nonnegative("beam.kv"),
        g=r.get("beam.g", 0.0),
    )
    damping = _damping(r, beam.l0)
    if damping is not None:
        beam = dataclasses.replace(beam, kv=damping.kv, alpha=damping.alpha)
    for name in ("rho_A", "EI", "l0", "M_L", "J_L", "kv", "g", "alpha"):
        key = f"damping.{name}" if damping is not None and name in ("kv", "alpha") else f"beam.{name}"
        _check_range(r, key, getattr(beam, name), zero=name not in ("rho_A", "EI", "l0"))

    basis = r.choice("modes.basis", BASES)
    n = r.get("modes.n")
    if n < 1:
        r.fail("modes.n", f"`modes.n` must be >= 1 (got {n})")
    if basis == "hermite-fe" and n % 2:
        r.fail("modes.n", f"`modes.n` must be even for basis hermite-fe, n = 2 * elements (got {n})")
    if n > MAX_N[basis]:
        r.fail(
            "modes.n",
            f"`modes.n` must be <= {MAX_N[basis]} for basis {basis} (got {n}; the limit: "
            f"generation time and accuracy, docs/scenes.md Limits)",
        )
    # l_ref is read (and checked) whatever the basis, but only the frozen basis uses it.
    l_ref = r.in_length_range("modes.l_ref", beam.l0, default=beam.l0)
    modes = Modes(
        basis=basis,
        n=n,
        l_ref=l_ref if basis == "frozen" else None,
        tracking=r.choice("modes.tracking", TRACKING, "table"),
    )

    switches = {"convection": r.get("effects.convection", True), "shape_rate": r.get("effects.shape_rate", True)}
    for name, parameter in EFFECT_PARAMETER.items():
        value = getattr(beam, parameter)
        if damping is not None and damping.zeta is not None and parameter in ("kv", "alpha"):
            value = max(damping.zeta)  # both coefficients follow from the ratios
        on = r.get(f"effects.{name}", value != 0)
        if on and value == 0:
            source, more = _EFFECT_KEY.get(parameter, (f"beam.{parameter}", ""))
            r.fail(
                f"effects.{name}",
                f"`effects.{name}` = true needs a nonzero `{source}`{more} (got {value!r}); set {source} or "
                f"switch the effect off",
            )
        switches[name] = on
    hub = _hub(r, beam)
    switches.update(_hub_effects(r, hub, beam))
    effects = Effects(**switches)

    t_end = r.positive("time.t_end")
    dt_out = r.positive("time.dt_out", t_end / 1000)
    if dt_out > t_end:
        r.fail("time.dt_out", f"`time.dt_out` must be <= time.t_end = {t_end!r} (got {dt_out!r})")
    rows = t_end / dt_out + 1
    if rows > MAX_ROWS or rows * (3 * n + 8) > MAX_VALUES:
        most = min(MAX_ROWS, MAX_VALUES // (3 * n + 8))
        r.fail(
            "time.dt_out",
            f"`time.dt_out` = {dt_out!r} gives {rows:.3g} output rows over time.t_end = "
            f"{t_end!r}; at most {most} rows are allowed at n = {n} (memory: "
            f"dt_out >= {t_end / (most - 1):.3g})",
        )
    time = Time(t_end=t_end, dt_out=dt_out)

    motion, l_min = _motion(r, beam.l0, time)
    problem = tip_ratio_problem(
        beam, modes, effects, l_min, "motion.l" if motion.axial == "prescribed" else "motion.l_init"
    )
    if problem:
        r.fail("beam.M_L", problem)
    initial = _initial(r, n)
    if r.has("initial.xi_basis"):
        xi_basis = r.choice("initial.xi_basis", tuple(dict.fromkeys(("clamped-mass", "clamped-free", basis))))
        initial = Initial(
            initial.xi, initial.xidot, initial.V0, None if xi_basis == basis else xi_basis, initial.static
        )
    solver = Solver(
        method=r.choice("solver.method", METHODS, "auto"),
        rtol=r.positive("solver.rtol", 1e-8),
        atol=r.positive("solver.atol", 1e-10),
        max_steps=r.get("solver.max_steps", 100000),
    )
    if solver.max_steps < 1:
        r.fail("solver.max_steps", f"`solver.max_steps` must be >= 1 (got {solver.max_steps})")
    if solver.max_steps > MAX_STEPS:
        r.fail("solver.max_steps", f"`solver.max_steps` must be <= 1e9 (got {solver.max_steps})")

    default_name = Path(source).stem if source != "<dict>" else "scene"
    return Scene(
        name=r.get("name", default_name),
        description=r.get("description", ""),
        beam=beam,
        modes=modes,
        effects=effects,
        motion=motion,
        initial=initial,
        solver=solver,
        time=time,
        source=source,
        ocp=_ocp(r, beam.l0, hub),
        damping=damping,
        hub=hub,
        mpc=_mpc(r),
        _data=data,
    )


def _mpc(r: _Reader) -> Mpc:
    """The [mpc] table (its defaults when absent)."""
    steps = r.get("mpc.steps", None)
    if steps is not None and not 1 <= steps <= MAX_MPC_STEPS:
        r.fail("mpc.steps", f"`mpc.steps` must be an integer in [1, {MAX_MPC_STEPS}] (got {steps})")
    extra = r.get("mpc.plant_extra_modes", 4)
    if not 0 <= extra <= MAX_EXTRA_MODES:
        r.fail(
            "mpc.plant_extra_modes",
            f"`mpc.plant_extra_modes` must be an integer in [0, {MAX_EXTRA_MODES}] (got {extra})",
        )
    errors = {}
    for name, default in (("EI_error", 0.05), ("M_L_error", 0.1)):
        value = r.get(f"mpc.{name}", default)
        if not -1 < value <= 10:
            r.fail(f"mpc.{name}", f"`mpc.{name}` must be in (-1, 10] (a relative error; got {value!r})")
        errors[name] = value
    return Mpc(steps=steps, plant_extra_modes=extra, measure=r.choice("mpc.measure", MEASURES, "vibration"), **errors)


def _damping(r: _Reader, l0: float) -> Damping | None:
    """The [damping] table, if given (then not beam.kv)."""
    given = [k for k in SCHEMA["damping"] if r.has(f"damping.{k}")]
    if not given:
        return None
    if r.has("beam.kv"):
        r.fail(
            "beam.kv",
            f"`beam.kv` and `damping.{given[0]}` are both given: give the damping in one place "
            f"(beam.kv alone is Kelvin-Voigt; [damping] says kelvin-voigt or rayleigh)",
        )
    rayleigh_only = [k for k in ("zeta", "alpha") if k in given]
    model = r.choice("damping.model", DAMPING_MODELS, "rayleigh" if rayleigh_only else "kelvin-voigt")
    if model == "kelvin-voigt" and rayleigh_only:
        r.fail(
            f"damping.{rayleigh_only[0]}",
            f"`damping.{rayleigh_only[0]}` needs damping.model = \"rayleigh\" (kelvin-voigt takes damping.kv only)",
        )
    if "zeta" not in given:
        if r.has("damping.l_ref"):
            r.fail("damping.l_ref", "`damping.l_ref` is the length of damping.zeta: give it with damping.zeta")
        return Damping(model, alpha=r.nonnegative("damping.alpha"), kv=r.nonnegative("damping.kv"))
    for k in ("alpha", "kv"):
        if k in given:
            r.fail(
                f"damping.{k}",
                f"`damping.zeta` and `damping.{k}` are both given: give the two ratios or the coefficients alpha, kv",
            )
    zeta = r.get("damping.zeta")
    if len(zeta) != 2 or not all(0 <= z < 1 for z in zeta):
        r.fail(
            "damping.zeta",
            f"`damping.zeta` must be two damping ratios [ζ1, ζ2] of modes 1 and 2, each in [0, 1) (got {list(zeta)})",
        )
    return Damping(model, zeta=(zeta[0], zeta[1]), l_ref=r.in_length_range("damping.l_ref", l0, default=l0))


def _ocp(r: _Reader, l0: float, hub: "Hub | None" = None) -> Ocp | None:
    """The [ocp] table, checked key by key (whether it is feasible is for the solver: runtime/control/optimize.py)."""
    if not isinstance(r.data.get("ocp"), dict) or not any(r.has(f"ocp.{k}") for k in SCHEMA["ocp"]):
        return None
    l_end, T = r.in_length_range("ocp.l_end", l0), r.positive("ocp.T")
    objective = r.choice("ocp.objective", OBJECTIVES, "effort")
    limits = {}
    for name in ("F_max", "U_max", "tip_max", "F_rate_max", "tau_max"):
        value = r.get(f"ocp.{name}", None)
        if value is not None and not value > 0:
            r.fail(f"ocp.{name}", f"`ocp.{name}` must be > 0 (got {value!r})")
        limits[name] = value
    intervals = r.get("ocp.intervals", 20)
    if not 2 <= intervals <= MAX_INTERVALS:
        r.fail("ocp.intervals", f"`ocp.intervals` must be an integer in [2, {MAX_INTERVALS}] (got {intervals})")
    if objective == "time" and limits["F_max"] is None:
        r.fail(
            "ocp.objective",
            "`ocp.objective = \"time\"` needs `ocp.F_max` (without a force limit the least time is zero)",
        )
    torque = hub is not None and hub.motion == "torque"
    for name in ("theta_end", "tau_max"):
        if r.has(f"ocp.{name}") and not torque:
            r.fail(f"ocp.{name}", f'`ocp.{name}` needs a torque-driven hub ([hub] motion = "torque")')
    transcription = r.choice("ocp.transcription", TRANSCRIPTIONS, "cvodes-shooting" if torque else "rk4-shooting")
    elements = r.get("ocp.elements", None)
    if elements is not None and not 1 <= elements <= MAX_ELEMENTS:
        r.fail("ocp.elements", f"`ocp.elements` must be an integer in [1, {MAX_ELEMENTS}] (got {elements})")
    hessian = r.choice("ocp.hessian", HESSIANS, "limited-memory" if transcription == "cvodes-shooting" else "exact")
    F_ends = r.choice("ocp.F_ends", F_ENDS, "free")
    if transcription == "rk4-shooting" and (limits["F_rate_max"] is not None or F_ends != "free"):
        r.fail(
            "ocp.transcription",
            "`ocp.F_rate_max` and `ocp.F_ends` need `ocp.transcription = \"collocation\"` or "
            "\"cvodes-shooting\" (rk4-shooting holds F on each interval)",
        )
    return Ocp(
        l_end=l_end,
        T=T,
        objective=objective,
        intervals=intervals,
        transcription=transcription,
        elements=elements,
        hessian=hessian,
        F_ends=F_ends,
        theta_end=r.get("ocp.theta_end", None),
        **limits,
    )


def _hub(r: _Reader, beam: Beam) -> Hub | None:
    """The [hub] table (None without one): the motion's keys checked against each other."""
    if not isinstance(r.data.get("hub"), dict):
        return None
    motion = r.choice("hub.motion", HUB_MOTIONS, "fixed")
    used = {
        "fixed": ("hub.theta",),
        "prescribed": ("hub.theta",),
        "torque": ("hub.torque", "hub.torque_table", "hub.torque_interp", "hub.theta_init", "hub.omega_init"),
    }
    keys = ("hub.theta", "hub.torque", "hub.torque_table", "hub.torque_interp", "hub.theta_init", "hub.omega_init")
    for key in keys:
        if key not in used[motion] and r.has(key):
            r.fail(key, f"`{key}` does not apply to hub.motion = {motion!r} (it uses {', '.join(used[motion])})")
    t_end = float(r.get("time.t_end", 1.0))
    grid = numpy.linspace(0.0, t_end, 2001)
    theta = torque = None
    if motion == "torque":
        if r.has("hub.torque_interp") and not r.has("hub.torque_table"):
            r.fail("hub.torque_interp", "`hub.torque_interp` applies to `hub.torque_table` only (not given)")
        interp = r.choice("hub.torque_interp", INTERP, "linear") if r.has("hub.torque_table") else "linear"
        torque = _expression_or_table(r, "hub.torque", "hub.torque_table", "tau", interp, t_end)
        with numpy.errstate(all="ignore"):
            taus = numpy.broadcast_to(numpy.asarray(torque(grid, numpy), float), grid.shape)
        if not numpy.all(numpy.isfinite(taus)):
            at = grid[~numpy.isfinite(taus)][0]
            r.fail("hub.torque", f"`hub.torque` = {torque.text!r} is not finite at t = {at:.6g}")
    else:
        theta = r.get("hub.theta", parse_expression("0", "hub.theta"))
        values = _on_grid(theta, grid)
        for name, v in zip(("θ", "dθ/dt", "d²θ/dt²"), values):
            bad = ~numpy.isfinite(v)
            if bad.any():
                r.fail(
                    "hub.theta",
                    f"`hub.theta` = {theta.text!r} must be twice differentiable on [0, t_end]: {name} is not "
                    f"finite at t = {grid[bad.argmax()]:.6g}",
                )
        if motion == "fixed" and numpy.ptp(values[0]) > 0:
            r.fail(
                "hub.theta",
                f"`hub.theta` = {theta.text!r} must be a constant for hub.motion = \"fixed\" "
                f"(it varies by {numpy.ptp(values[0]):.3g} rad); a θ(t) is hub.motion = \"prescribed\"",
            )
    return Hub(
        motion=motion,
        theta=theta,
        torque=torque,
        theta_init=r.get("hub.theta_init", 0.0),
        omega_init=r.get("hub.omega_init", 0.0),
        J_h=_beam_number(r, "hub.J_h"),
        r_h=_beam_number(r, "hub.r_h"),
    )


def _beam_number(r: _Reader, key: str) -> float:
    """A nonnegative number of the hub, 0 or inside BEAM_RANGE like the beam's own."""
    value = r.nonnegative(key)
    _check_range(r, key, value, zero=True)
    return value


def _check_range(r: _Reader, key: str, value: float, zero: bool) -> None:
    """|value| inside BEAM_RANGE (or 0 where zero is allowed): beyond, products of a few overflow."""
    lo, hi = BEAM_RANGE
    if abs(value) > hi or (abs(value) < lo and not (zero and value == 0)):
        allowed = "0 or of magnitude in [1e-30, 1e30]" if zero else "in [1e-30, 1e30]"
        r.fail(
            key,
            f"`{key}` must be {allowed} (got {value!r}): beyond, the "
            f"model's products overflow or underflow double precision (docs/scenes.md, Limits)",
        )


def _hub_effects(r: _Reader, hub: Hub | None, beam: Beam) -> dict:
    """hub_rotation (default: iff [hub] is given) and axial_stress (default: iff the hub may turn, or
    gravity has a component along a fixed inclined beam)."""
    rotation = r.get("effects.hub_rotation", hub is not None)
    if rotation and hub is None:
        r.fail("effects.hub_rotation", "`effects.hub_rotation` = true needs a [hub] table (hub.motion, ...)")
    if hub is not None and not rotation and (hub.motion != "fixed" or hub.angle0 != 0 or hub.r_h or hub.J_h):
        r.fail(
            "effects.hub_rotation",
            "`effects.hub_rotation` = false leaves out the [hub] table, which is not at rest at θ = 0; "
            "remove [hub] or switch the effect on",
        )
    along = hub is not None and hub.motion == "fixed" and beam.g != 0 and abs(math.sin(hub.angle0)) > 0
    turning = hub is not None and hub.motion != "fixed"
    stress = r.get("effects.axial_stress", rotation and (turning or along))
    if stress and not rotation:
        r.fail("effects.axial_stress", "`effects.axial_stress` = true needs effects.hub_rotation (a [hub] table)")
    return {"hub_rotation": rotation, "axial_stress": stress}


def hub_warning(scene: "Scene") -> str | None:
    """One line when a turning hub runs without axial_stress (the linear model softens), else None."""
    if scene.hub is not None and scene.effects.hub_rotation and not scene.effects.axial_stress:
        if scene.hub.motion != "fixed":
            return (
                "effects.axial_stress = false with a turning hub: the centripetal tension is left out and "
                "the beam softens with speed (it diverges past its first frequency; docs/model.md)"
            )
    return None


def _table_keys(name: str, f, interp: str | None) -> dict:
    """The scene keys of motion.l / motion.F / hub.torque: the expression's text, or the table's file
    and interpolation (its key interp; None: a spline, which has no choice)."""
    if isinstance(f, Tabulated):
        return {f"{name}_table": str(f.path), **({interp: f.kind} if interp else {})}
    return {name: f.text}


def _expression_or_table(r: _Reader, key: str, table: str, column: str, kind: str, t_end: float):
    """An expression key (motion.l, motion.F, hub.torque), or the table that replaces it (key_table:
    its `column`, read as `kind`)."""
    given = [k for k in (key, table) if r.has(k)]
    if len(given) == 2:
        # an override of one replaces the other written in the file; both in one place is an error
        override = [k for k in given if k in r.set_from]
        if len(override) != 1:
            r.fail(table, f"`{key}` and `{table}` are both given; use one of them")
        given = override
    if table not in given:
        if not r.has(key):
            r.fail(key, f"`{key}` is required (missing; or give `{table}`)")
        return r.get(key)
    folder = Path(r.source).parent if r.source != "<dict>" else Path.cwd()
    try:
        return load_tabulated(r.get(table), table, column, kind, folder, t_end)
    except SceneError as exc:
        r.fail(table, str(exc))


# prescribed lengths (text, grid size, t_end, l0) that passed the grid check below (5 ms: a table
# or expression file is not kept, its contents may change)
_CHECKED_LENGTHS: dict = {}  # -> the shortest length on the grid


def check_grid(time: Time) -> numpy.ndarray:
    """The times at which a prescribed motion is checked (and its length range taken, runtime/integrate/simulate.py):
    at least 10 001 points, 4 per output interval, at most 400 001."""
    return numpy.linspace(0.0, time.t_end, int(min(max(10_001, 4 * time.t_end / time.dt_out + 1), 400_001)))


def _between_points(l, grid: numpy.ndarray, low: float, high: float):
    """(t, l(t)) of a prescribed length outside [low, high] between the grid's points, or None: an
    expression by interval bounds on each grid step (axbeam/bounds.py), a table's spline at its
    knots and at the extrema of each cubic piece."""
    if isinstance(l, Expression):
        from axbeam.bounds import find_outside

        return find_outside(l, grid, low, high)
    ts = numpy.r_[l.t, l.spline.derivative().roots(extrapolate=False)] if l.kind == "spline" else l.t
    ts = ts[(ts >= 0) & (ts <= grid[-1])]
    v = l.derivatives(ts)[0]
    bad = ~((v >= low) & (v <= high))
    return (float(ts[bad.argmax()]), float(v[bad.argmax()])) if bad.any() else None


def _jump(l: Expression, grid: numpy.ndarray, values, l0: float):
    """(t, dl) of a jump in a prescribed l (where(t < a, 2, 1): U = dl/dt = 0 on both sides), or None.

    On each grid interval the change of l is compared with its Hermite quadrature from U and dU/dt
    at the ends, exact to O(h^5) for a smooth l; an interval whose change exceeds what U and dU/dt
    allow (h (|U_k| + |U_k+1|) + h^2 (|dU_k| + |dU_k+1|) + 1e-9 l0) is sampled again 256 times finer: a
    jump keeps its size there, a smooth but fast l (a false alarm) does not."""
    l_, U, Ud = values
    h = numpy.diff(grid)

    def excess(l_, U, Ud, h):
        with numpy.errstate(all="ignore"):
            rest = numpy.abs(numpy.diff(l_) - h * (U[1:] + U[:-1]) / 2 - h * h * (Ud[:-1] - Ud[1:]) / 12)
            allowed = h * (numpy.abs(U[1:]) + numpy.abs(U[:-1])) + h * h * (numpy.abs(Ud[1:]) + numpy.abs(Ud[:-1]))
        return rest, rest > allowed + 1e-9 * l0

    rest, flagged = excess(l_, U, Ud, h)
    for k in numpy.nonzero(flagged)[0][numpy.argsort(-rest[flagged])][:8]:
        fine = numpy.linspace(grid[k], grid[k + 1], 257)
        v = _on_grid(l, fine)
        sub, bad = excess(v[0], v[1], v[2], numpy.diff(fine))
        if bad.any() and sub[bad].max() >= 0.5 * rest[k]:
            i = int(numpy.nonzero(bad)[0][numpy.argmax(sub[bad])])
            return float(fine[i]), float(v[0][i + 1] - v[0][i])
    return None


def _motion(r: _Reader, l0: float, time: Time) -> tuple[Motion, float]:
    """The motion and the shortest length the run visits (prescribed), or its table starts at (force)."""
    axial = r.choice("motion.axial", AXIAL)
    used = {
        "prescribed": ("motion.l", "motion.l_table"),
        "force": ("motion.F", "motion.F_table", "motion.F_interp", "motion.l_init", "motion.U_init"),
    }[axial]
    for key in (
        "motion.l",
        "motion.l_table",
        "motion.F",
        "motion.F_table",
        "motion.F_interp",
        "motion.l_init",
        "motion.U_init",
    ):
        if key not in used and r.has(key):
            r.fail(key, f"`{key}` does not apply to motion.axial = {axial!r} (it uses {', '.join(used)})")
    if r.has("motion.F_interp") and not r.has("motion.F_table"):
        r.fail("motion.F_interp", "`motion.F_interp` applies to `motion.F_table` only (not given)")
    grid = check_grid(time)
    if axial == "prescribed":
        l = _expression_or_table(r, "motion.l", "motion.l_table", "l", "spline", time.t_end)
        checked = (l.text, grid.size, time.t_end, l0) if isinstance(l, Expression) else None
        if checked in _CHECKED_LENGTHS:  # passed before: simulate(scene, rtol=...) re-builds the scene
            return Motion(axial=axial, l=l, F=None, l_init=None, U_init=0.0), _CHECKED_LENGTHS[checked]
        values = _on_grid(l, grid)
        # the run evaluates l both through casadi (the right-hand side) and numpy (the length range):
        # a simplification that folds 0*sqrt(-1-t) to 0 in one route must not hide a NaN in the other
        with numpy.errstate(all="ignore"):
            direct = numpy.broadcast_to(numpy.asarray(l(grid, numpy), float), grid.shape)
        for name, v in zip(("l", "l", "dl/dt", "d2l/dt2"), [direct, *values]):
            bad = ~numpy.isfinite(v)
            if bad.any():
                r.fail(
                    l.key,
                    f"`{l.key}` = {l.text!r} must be twice differentiable on [0, t_end]: "
                    f"{name} is not finite at t = {grid[bad.argmax()]:.6g}",
                )
        lengths = values[0]
        outside = (lengths <= 0) | (lengths > l0 * (1 + 1e-12))
        if outside.any():
            i = outside.argmax()
            r.fail(
                l.key,
                f"`{l.key}` = {l.text!r} must stay in (0, l0] = (0, {l0!r}] for t in "
                f"[0, {time.t_end!r}] (got l({grid[i]:.6g}) = {lengths[i]:.6g})",
            )
        short = lengths < MIN_LENGTH * l0
        if short.any():
            i = short.argmax()
            r.fail(
                l.key,
                f"`{l.key}` = {l.text!r} must stay >= 1e-6 l0 = {MIN_LENGTH * l0:.6g} m, the shortest "
                f"length a run may visit (got l({grid[i]:.6g}) = {lengths[i]:.6g}; docs/scenes.md, Limits)",
            )
        between = _between_points(l, grid, MIN_LENGTH * l0, l0 * (1 + 1e-12))
        if between is not None:
            r.fail(
                l.key,
                f"`{l.key}` = {_clip(l.text)!r} leaves [1e-6 l0, l0] = [{MIN_LENGTH * l0:.6g}, {l0!r}] m "
                f"between the check points: l({between[0]:.9g}) = {between[1]:.6g} (found by bounding l "
                f"between the points of the check grid, step {grid[1] - grid[0]:.3g} s; docs/scenes.md, Limits)",
            )
        jump = None
        if isinstance(l, Expression):  # a spline is C²; a step centred on a grid point looks like a
            shifted = grid[:-1] + 0.381966 * (grid[1] - grid[0])  # steep slope there: a shifted grid too
            jump = _jump(l, grid, values, l0) or _jump(l, shifted, _on_grid(l, shifted), l0)
        if jump is not None:
            r.fail(
                l.key,
                f"`{l.key}` = {_clip(l.text)!r} jumps by {jump[1]:.6g} m near t = {jump[0]:.6g} s: a prescribed "
                f"length must be continuous (twice differentiable), its change matching U = dl/dt",
            )
        l_min = float(lengths.min())
        if checked is not None and len(_CHECKED_LENGTHS) < 256:
            _CHECKED_LENGTHS[checked] = l_min
        return Motion(axial=axial, l=l, F=None, l_init=None, U_init=0.0), l_min
    F_kind = r.choice("motion.F_interp", INTERP, "linear") if r.has("motion.F_table") else "linear"
    F = _expression_or_table(r, "motion.F", "motion.F_table", "F", F_kind, time.t_end)
    with numpy.errstate(all="ignore"):
        forces = numpy.broadcast_to(F(grid, numpy), grid.shape)
    bad = ~numpy.isfinite(forces)
    if bad.any():
        r.fail(F.key, f"`{F.key}` = {F.text!r} is not finite at t = {grid[bad.argmax()]:.6g}")
    l_init = r.in_length_range("motion.l_init", l0)
    # the coefficient table of a force-driven run starts at min(l_init/2, l0/20) (runtime/integrate/simulate.py)
    return Motion(axial=axial, l=None, F=F, l_init=l_init, U_init=r.get("motion.U_init", 0.0)), min(
        0.5 * l_init, 0.05 * l0
    )


def _on_grid(expr: Expression, grid: numpy.ndarray) -> list[numpy.ndarray]:
    """l, dl/dt and d²l/dt² of a prescribed length on a time grid (casadi, as the runtime does;
    a table's spline by its own derivatives)."""
    import casadi

    if isinstance(expr, Tabulated):
        return list(expr.derivatives(grid))

    t = casadi.SX.sym("t")
    f = casadi.Function("l_U_dU", [t], list(kinematics(expr(t, casadi), t)))
    with numpy.errstate(all="ignore"):
        return [numpy.asarray(v, dtype=float).ravel() for v in f.map(grid.size, "serial")(grid[None, :])]


def _initial(r: _Reader, n: int) -> Initial:
    out = {}
    for name in ("xi", "xidot"):
        key = f"initial.{name}"
        values = r.get(key, ())
        if len(values) > n:
            r.fail(key, f"`{key}` has {len(values)} entries, more than modes.n = {n}")
        out[name] = tuple(values) + (0.0,) * (n - len(values))
    V0 = r.get("initial.V0", None)
    if V0 is not None:
        if V0 < 0:
            r.fail("initial.V0", f"`initial.V0` must be >= 0 (got {V0!r})")
        if any(out["xi"]):
            r.fail(
                "initial.V0",
                "`initial.V0` and a nonzero `initial.xi` are both given; "
                "use one of them (V0 sizes mode 1 to that potential energy)",
            )
    static = r.get("initial.static", False)
    if static and (any(out["xi"]) or any(out["xidot"]) or V0 is not None):
        r.fail(
            "initial.static",
            "`initial.static = true` is a state of its own: it cannot be combined "
            "with a nonzero `initial.xi`, `initial.xidot` or `initial.V0`",
        )
    return Initial(xi=out["xi"], xidot=out["xidot"], V0=V0, static=static)
