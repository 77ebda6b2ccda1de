"""Settings for the whole suite.

Hypothesis runs derandomized: the examples of a property test are the same in every run, so the
suite passes or fails the same way on every machine (the house rule of fixed seeds). A new
example found by a random search (``pytest --hypothesis-profile=explore``) is then a finding to
fix or to add as an ``@example``, not a failure that comes and goes in CI.
"""

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")
