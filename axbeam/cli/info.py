"""`axbeam keys`, `axbeam cache`, `axbeam modes`: what the scene keys, the cache and a basis are."""

from __future__ import annotations

import json
import math

from axbeam.errors import SceneError

__all__ = ["keys", "cache", "modes"]


def keys(args) -> int:
    """`axbeam keys [--markdown]`."""
    from axbeam.runtime.outputs.files import COLUMNS, column_reference
    from axbeam.scene import KEY_DOCS, SCHEMA, key_reference

    if args.markdown:
        print(key_reference() + "\n" + column_reference(), end="")
        return 0
    for section, keys in SCHEMA.items():
        for name in keys:
            key = f"{section}.{name}" if section else name
            d = KEY_DOCS[key]
            unit = "" if d.unit == "-" else f" [{d.unit}]"
            print(f"{key}{unit}: {d.allowed.replace(chr(92), '')}; default {d.default}. {d.meaning}")
    print("\ntrajectory.csv columns (i = 1 … n):")
    for name, unit, meaning in COLUMNS:
        print(f"{name} [{unit}]: {meaning}")
    return 0


def cache(args) -> int:
    """`axbeam cache [--clear] [--older-than DAYS]`."""
    from axbeam.build import entry_size, cache_dir, cache_entries, prune_cache

    if args.older_than is not None and not (math.isfinite(args.older_than) and args.older_than >= 0):
        raise SceneError(f"`--older-than` must be a number of days >= 0 (got {args.older_than!r})")
    if args.clear or args.older_than is not None:
        removed, freed = prune_cache(None if args.clear else args.older_than)
        print(f"{cache_dir()}: removed {removed} entries, {freed / 1e6:.1f} MB")
        return 0
    entries = cache_entries()
    print(
        f"{cache_dir()}: {len(entries)} entries, {sum(map(entry_size, entries)) / 1e6:.1f} MB "
        f"(`axbeam cache --clear` or `--older-than DAYS` prunes it; everything is rebuilt on demand)"
    )
    return 0


def modes(args) -> int:
    """`axbeam modes SCENE [--l L] [--n N] [--json]`."""
    from axbeam.scene import load_scene

    overrides = list(args.set) + ([f"modes.n={args.n}"] if args.n is not None else [])
    scene = load_scene(args.scene, overrides)
    beam, m = scene.beam, scene.motion
    l = args.l if args.l is not None else (float(m.l(0.0)) if m.axial == "prescribed" else m.l_init)
    from axbeam.scene import check_length

    check_length(l, scene, "--l")  # (0, l0], >= 1e-6 l0 and the tip ratios (docs/scenes.md, Limits)

    from axbeam.modes import modes_report
    from axbeam.models import damping_ratios, effective_tip, scene_basis

    # The basis of the system being modelled: a tip load switched off is not in it.
    M_L, J_L = effective_tip(scene)
    basis = scene_basis(scene)
    report = modes_report(basis, l, beam.EI, beam.rho_A)
    out = {"l": float(report.get("l", l))}
    for key in ("beta", "omega", "f"):
        out[key] = [float(x) for x in report[key]]
    out["zeta"] = [float(z) for z in damping_ratios(scene, report["omega"])]
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"{scene.modes.basis} basis of {scene.name}: n = {scene.modes.n}, l = {out['l']:g} m, "
        f"EI = {beam.EI:g} N m^2, rho_A = {beam.rho_A:g} kg/m, M_L = {M_L:g} kg, J_L = {J_L:g} kg m^2"
    )
    print(f"{'i':>3} {'beta_i':>16} {'omega_i [rad/s]':>18} {'f_i [Hz]':>16} {'zeta_i':>12}")
    for i, (b, w, f, z) in enumerate(zip(out["beta"], out["omega"], out["f"], out["zeta"]), start=1):
        print(f"{i:>3} {b:>16.10g} {w:>18.10g} {f:>16.10g} {z:>12.6g}")
    return 0
