"""How the suite is spread over pytest-xdist's workers (the README's test command runs two,
`-n 2 --dist loadgroup`): each test file runs whole on one worker, so its module fixtures
are built once, and the files that share the installed Blender home (tests/addon/conftest.py's
blender_home, whose kernel cache the first of them fills with one cold compile) run on the
same worker, in file order. The test of Blender's window runs after the rest, alone (the
README's command): its session once hung with the other worker busy, and its steps are
timed by a user's clock. Without xdist the marks do nothing."""
import pytest

# the files that run Debian's `blender` with the session's installed add-on
SHARED_BLENDER_HOME = {"test_e2e_blender.py", "test_lifecycle_blender.py", "test_viewport_window.py"}


@pytest.hookimpl(tryfirst=True)           # before xdist names the items by their group
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            name = item.path.name
            group = "blender_home" if name in SHARED_BLENDER_HOME else str(item.path.relative_to(config.rootpath))
            item.add_marker(pytest.mark.xdist_group(group))
