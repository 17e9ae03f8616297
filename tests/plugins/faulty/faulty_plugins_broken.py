"""A plugin whose import fails (a dependency that is not installed)."""

import seagrip_a_dependency_that_is_not_installed  # noqa: F401


def make(params, config):
    raise AssertionError("never reached")
