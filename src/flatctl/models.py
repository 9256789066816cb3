"""Deprecated since 0.2.0 (removed in 0.3.0): the built-in models are in the public door.

Use ``flatctl.unicycle()``, ``flatctl.extended_unicycle()`` or ``flatctl.builtin(name)``
(all from :mod:`flatctl.symbolic`). Importing this module warns once with that spelling.
"""

import warnings

from .symbolic import BUILTIN_MODELS, builtin, extended_unicycle, unicycle

warnings.warn("flatctl.models is deprecated since flatctl 0.2.0 and goes in 0.3.0: use "
              "flatctl.unicycle(), flatctl.extended_unicycle() or flatctl.builtin(name).",
              DeprecationWarning, stacklevel=2)

__all__ = ["BUILTIN_MODELS", "builtin", "extended_unicycle", "unicycle"]
