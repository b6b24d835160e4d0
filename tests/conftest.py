"""Suite-wide settings.

Property tests draw the same examples on every machine and in every run (derandomize, no
example database in the working folder that concurrent runs would share), so that a failure
seen on one machine is seen on another. Tests that want more exploration say so themselves.
"""

from hypothesis import settings

settings.register_profile("reproducible", derandomize=True, database=None)
settings.load_profile("reproducible")
