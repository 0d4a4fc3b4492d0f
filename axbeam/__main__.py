"""`python -m axbeam`: the same as the `axbeam` command."""

from axbeam.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
