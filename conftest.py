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
