"""axbeam: equations of motion of a flexible beam sliding through a prismatic joint.

Pipeline (one module per stage):
  scene (axbeam.scene) -> mode basis (axbeam.modes) -> sympy derivation (axbeam.derive)
  -> generated CasADi functions and C (axbeam.generated) -> integration (axbeam.runtime)

    import axbeam
    scene = axbeam.load_scene("scenes/paper-retraction.toml", ["modes.n=6"])
    result = axbeam.simulate(scene)           # Result: t, l, F, tip, xi, ..., success, message
    print(result.energy_error, result.tip.max())
    axbeam.run("scenes/paper-extension.toml", out="out/ext", set={"modes.n": 6})   # + files
"""
from .errors import AxbeamError, BuildError, SceneError, SolverError
from .scene import load_scene, scene_from_dict

__version__ = "0.1.0"
__all__ = ["load_scene", "scene_from_dict", "simulate", "run", "model", "AxbeamError", "SceneError",
           "BuildError", "SolverError"]


def simulate(scene, method=None, **kw):
    """Integrate a scene (a Scene or a path to a TOML file); returns a runtime Result."""
    from .runtime.simulate import simulate as _simulate
    if not hasattr(scene, "modes"):
        scene = load_scene(scene)
    return _simulate(scene, method=method, **kw)


def run(scene_or_path, out=None, set=None, method=None, plots=True, progress=None):
    """Load a scene (with dotted-key overrides in `set`), simulate, and write outputs into `out`."""
    from .runtime.api import run as _run
    return _run(scene_or_path, out=out, set=set, method=method, plots=plots, progress=progress)


def model(scene):
    """The generated model a scene uses (CasADi Functions M, h, k, ... by name), generated if needed."""
    from .models import ensure_model, scene_spec
    if not hasattr(scene, "modes"):
        scene = load_scene(scene)
    return ensure_model(scene_spec(scene))
