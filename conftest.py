"""Test-wide setup for the suite and the doctests of the package.

Built shared libraries go to a fresh per-run cache directory (never the user's cache),
and matplotlib draws off-screen.
"""

import os
import tempfile

import matplotlib

matplotlib.use("Agg")

if "FLATCTL_CACHE_DIR" not in os.environ:
    os.environ["FLATCTL_CACHE_DIR"] = tempfile.mkdtemp(prefix="flatctl-test-cache-")

# Property tests draw the same examples on every run (reproducible CI); set
# HYPOTHESIS_PROFILE=explore to draw new ones while developing.
try:
    from hypothesis import settings

    settings.register_profile("reproducible", derandomize=True)
    settings.register_profile("explore", derandomize=False)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reproducible"))
except ImportError:  # pragma: no cover - hypothesis is a test extra
    pass
