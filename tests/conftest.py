import os
import sys
from pathlib import Path

# One BLAS thread (before numpy loads, here and in xdist workers, which inherit the
# environment): the suite's matrices are small, and extra OpenBLAS threads only spin when the
# workers share the cores (see the Makefile's test target)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hypothesis import HealthCheck, settings

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))
sys.path.insert(0, str(ROOT / "tests"))

# The same 40 examples per test on every run (derandomize: reproducible, and no example
# database to read and write); "thorough" draws 400 fresh ones.
settings.register_profile(
    "default",
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile("thorough", max_examples=400, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
collect_ignore = ["fixtures"]
