"""The project's error hierarchy: user mistakes become one-line messages in the CLI."""


class AxbeamError(Exception):
    """Base class of every error axbeam raises on purpose."""


class SceneError(AxbeamError, ValueError):
    """A scene file or override is invalid: names the key, the value and what is allowed."""


class BuildError(AxbeamError, RuntimeError):
    """Deriving or compiling a model failed; carries the compiler command and its output."""


class SolverError(AxbeamError, RuntimeError):
    """An integration failed or left the admissible length range."""
