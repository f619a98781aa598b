"""Hypothesis profiles: 'default' (500 cases per law), 'thorough' (5,000), 'quick' (50).

Select with HYPOTHESIS_PROFILE=thorough pytest property_tests.
"""

import os

from hypothesis import HealthCheck, settings

_common = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("default", max_examples=500, **_common)
settings.register_profile("thorough", max_examples=5000, **_common)
settings.register_profile("quick", max_examples=50, **_common)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
