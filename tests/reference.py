"""The plain-Python reference of a run lives in the package (abm.reference), so a plug-in's own tests can hold
its rule to it; the tests import it under this old name."""

from abm.reference import *  # noqa: F401,F403
from abm.reference import ReferenceRun, belief, compare_with_kernel  # noqa: F401
