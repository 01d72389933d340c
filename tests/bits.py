"""``same_bits(a, b)``: two arrays hold the same floating-point bits, except that a NaN may be
any NaN (numpy and LLVM pick different ones), for the tests that compare a compiled kernel
with the numpy form it replaces."""

import numpy as np


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    nan = np.isnan(a)
    as_int = np.dtype(f"i{a.dtype.itemsize}")
    return (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(nan, np.isnan(b))
            and np.array_equal(a[~nan].view(as_int), b[~nan].view(as_int)))
