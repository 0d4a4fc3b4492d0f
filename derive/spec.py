"""What selects a model: its spec and key (no sympy here: the runtime imports this)."""
from __future__ import annotations

import hashlib
import json

GENERATOR_VERSION = "1"
EFFECTS = ("convection", "shape_rate", "tip_mass", "rotary_inertia", "gravity", "damping")
# the beam parameters every generated function takes, in this order
PARAMETERS = ("rho_A", "EI", "l0", "M_L", "J_L", "g", "kv")


def model_spec(basis: str, l_dependent: bool, n: int, effects) -> dict:
    """Everything that enters the equations' form (numbers enter at run time)."""
    unknown = set(effects) - set(EFFECTS)
    if unknown:
        raise ValueError(f"unknown effects {sorted(unknown)}; allowed: {', '.join(EFFECTS)}")
    return {"generator": GENERATOR_VERSION, "basis": basis, "l_dependent": bool(l_dependent),
            "n": int(n), "effects": [e for e in EFFECTS if e in set(effects)]}


def model_key(spec: dict) -> str:
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:10]
    return f"{spec['basis']}-n{spec['n']}-{digest}"
