"""The suite's order: the tests that start processes first, the many short in-process ones after.

pytest-xdist hands tests to the workers in collection order (groups of several tests first), so
the long ones (ROS graphs, the offline install) go out while the short ones are left to fill the
workers at the end, and no worker is left alone with a long test while the others are idle.
The order within each part stays the collection order; every worker sorts the same way.
"""

from pathlib import Path

HERE = Path(__file__).resolve().parent
#: Tests of these files start processes that run for seconds each.
PROCESSES_FIRST = (HERE / "agrefine_ros", HERE / "test_packaging.py")


def _starts_processes(item) -> bool:
    path = Path(item.path)
    return any(path == p or p in path.parents for p in PROCESSES_FIRST)


def pytest_collection_modifyitems(items):
    items.sort(key=lambda item: not _starts_processes(item))  # stable: False (processes) first
