"""Deprecated alias of :mod:`lmi_ptc.robust` (the module was renamed).

``from lmi_ptc.lmi import certified_delta_theta`` keeps working, with a
:class:`DeprecationWarning`; new code imports from :mod:`lmi_ptc.robust`.
"""

import warnings

from .robust import *  # noqa: F401,F403
from .robust import __all__  # noqa: F401

warnings.warn("lmi_ptc.lmi is now lmi_ptc.robust; import from there", DeprecationWarning,
              stacklevel=2)
