"""The `axbeam` command: the parser, `main` and signal handling in axbeam/cli/app.py, each
command's handler in a module of its own here (run.py, derive.py, ...), imported when it runs."""

from .app import build_parser, main

__all__ = ["main", "build_parser"]
