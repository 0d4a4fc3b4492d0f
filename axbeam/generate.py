"""Make sure a scene's generated model exists and is current (`axbeam derive` is axbeam/cli/derive.py)."""

from __future__ import annotations

__all__ = ["derive_scene"]


def derive_scene(scene_or_path, set=None, force: bool = False, log=None):
    """The (re)generated Model of a scene: `derive_scene("scenes/paper-retraction.toml").manifest`."""
    from .models import GENERATED_DIR, ensure_model, scene_spec
    from axbeam.runtime.api import load

    scene = load(scene_or_path, set)
    return ensure_model(scene_spec(scene), force=force, log=log, into=GENERATED_DIR)
