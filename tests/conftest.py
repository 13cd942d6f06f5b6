"""The whole suite: the longest modules start first, so that the rest runs beside them on the other workers."""
from __future__ import annotations

#: Modules whose tests take longest (a colcon build of the workspace, a pip install into a fresh venv, DDS lease
#: and grace timeouts), in the order they start.
LONG_FIRST = ("tests/agrefine_ros/test_colcon_install.py", "tests/test_packaging.py",
              "tests/agrefine_ros/test_liveness_cut.py")


def pytest_collection_modifyitems(items):
    """Reorder the collected tests (a stable sort): :data:`LONG_FIRST` first, the rest as collected."""
    def rank(item):
        path = item.nodeid.split("::", 1)[0]
        return LONG_FIRST.index(path) if path in LONG_FIRST else len(LONG_FIRST)
    items.sort(key=rank)
