"""Loaded at start-up by every Python process a profiled test starts (``make
test-profile`` puts this folder first on the ``PYTHONPATH`` they inherit): their compiles
and lifetimes go into the profile too (tests/suite_profile.py)."""

import os

# A test exports PYTEST_CURRENT_TEST while it runs; pytest-xdist's workers start before any
# test, so they are left to the plugin itself.
if os.environ.get("SUITE_PROFILE_DIR") and os.environ.get("PYTEST_CURRENT_TEST"):
    os.environ["SUITE_PROFILE_CHILD"] = "1"
    try:
        import suite_profile
        suite_profile.child_start()
    except Exception:  # noqa: BLE001 - a profile must never break the child it watches
        pass
