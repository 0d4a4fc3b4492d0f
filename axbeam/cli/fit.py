"""`axbeam fit SCENE --data tip.csv --params EI,kv,M_L --out DIR` (runtime/studies/fit.py)."""

from __future__ import annotations

import json

from axbeam.scene import load_scene
from axbeam.runtime.studies import fit as study
from axbeam.runtime.studies.linearize import check_study_out

__all__ = ["fit"]


def fit(args) -> int:
    """`axbeam fit SCENE --data tip.csv --params EI,kv,M_L --out DIR`."""
    scene = load_scene(args.scene, args.set)
    names = [s.strip() for s in str(args.params).split(",") if s.strip()]
    t, tip = study.read_tip(args.data)
    study.TipModel(scene, names, t)  # checks the names before any work
    check_study_out(args.out, "fit", "fit.json", ["fit.json", "fit.png"])
    rep = study.fit(scene, names, t, tip)
    study.write_fit(args.out, scene, names, t, tip, rep)
    print(json.dumps(rep["params"]))
    return 0
