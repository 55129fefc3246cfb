"""A plugin module whose import fails, as one with a missing dependency does (never collected: no test_ prefix)."""

import uavtrack_tests_no_such_dependency  # noqa: F401


class Anything:
    pass
