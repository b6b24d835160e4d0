"""What decides the last bits of a float computation on this machine.

The same code on the same inputs gives the same bits only where the numeric kernels are the
same. Those are chosen at run time, per CPU:

- numpy dispatches its ufunc loops (exp, sin, reductions ...) to the widest SIMD level the CPU
  has, unless ``NPY_DISABLE_CPU_FEATURES`` turns some off;
- OpenBLAS (bundled by numpy and by scipy, behind ``@``, ``solve``, ``expm``) picks a kernel
  per CPU family (SkylakeX, Haswell, Zen ...), and a matrix product's sums come out in another
  order;
- the C library's libm picks FMA or plain variants of its functions (``math.exp`` ...).

:func:`numeric_fingerprint` names each of them, so a recording made on one machine can say
whether another machine should reproduce it to the bit.
"""

from __future__ import annotations

import platform
import sys

import numpy as np
import scipy
from threadpoolctl import threadpool_info


def numpy_simd_found() -> list[str]:
    """The SIMD dispatch targets numpy uses here (what ``numpy.show_runtime()`` calls found)."""
    try:
        from numpy._core import _multiarray_umath as umath  # numpy 2
    except ImportError:
        from numpy.core import _multiarray_umath as umath  # numpy 1.26

    features = umath.__cpu_features__
    return [name for name in umath.__cpu_dispatch__ if features.get(name)]


def blas_kernels() -> list[str]:
    """Each loaded BLAS library with the kernel family it chose for this CPU."""
    import scipy.linalg  # noqa: F401 - loads scipy's own OpenBLAS, which the flight code uses

    return sorted(
        f"{lib.get('internal_api')} {lib.get('version')} {lib.get('architecture')}"
        for lib in threadpool_info()
        if lib.get("user_api") == "blas"
    )


def numeric_fingerprint() -> dict[str, object]:
    libc, libc_version = platform.libc_ver()
    return {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "libc": f"{libc} {libc_version}".strip(),
        "numpy": np.__version__,
        "numpy_simd": numpy_simd_found(),
        "scipy": scipy.__version__,
        "blas": blas_kernels(),
    }


if __name__ == "__main__":
    for key, value in numeric_fingerprint().items():
        print(f"{key:11s} {value}", file=sys.stdout)
