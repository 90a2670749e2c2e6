"""Shared bits of the examples: a numpy-only ZOH discretisation (no scipy needed)."""

import numpy as np


def expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with an 18-term Taylor series (plenty for the
    small, well-scaled matrices of the examples)."""
    norm = np.linalg.norm(m, 1)
    s = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0 else 0
    a = m / 2**s
    out, term = np.eye(m.shape[0]), np.eye(m.shape[0])
    for k in range(1, 19):
        term = term @ a / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def zoh(a: np.ndarray, b: np.ndarray, ts: float):
    """(A_d, B_d) of x' = A x + B u with u held over each sample (exact, by the block exponential)."""
    n, m = b.shape
    e = expm(np.block([[a, b], [np.zeros((m, n + m))]]) * ts)
    return e[:n, :n], e[:n, n:]
