"""Suite-wide rules: nothing is skipped (issue 20: a skip meant the README's install did not
install what a test uses; it now fails the run instead of hiding), and the fixtures many files share
(plain helpers are in tests/helpers.py)."""

import pytest


def pytest_sessionfinish(session, exitstatus):
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter is not None else []
    if skipped and exitstatus == 0:
        reporter.write_line(
            f"{len(skipped)} test(s) skipped: the suite must run everything (install with `pip install -e '.[test]'`)",
            red=True,
        )
        session.exitstatus = 1


@pytest.fixture
def user(tmp_path):
    """A user's folder: an output folder with a file of theirs, and a file beside it."""
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("the user's notes")
    (tmp_path / "thesis.tex").write_text("\\documentclass{article}")
    return tmp_path
