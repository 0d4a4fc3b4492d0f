"""Suite-wide rules: nothing is skipped (issue 20: a skip meant the README's install did not
install what a test uses; it now fails the run instead of hiding)."""


def pytest_sessionfinish(session, exitstatus):
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter is not None else []
    if skipped and exitstatus == 0:
        reporter.write_line(f"{len(skipped)} test(s) skipped: the suite must run everything "
                            f"(install with `pip install -e '.[test]'`)", red=True)
        session.exitstatus = 1
