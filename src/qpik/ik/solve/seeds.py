"""The random streams of many solves at once: ``numpy.random.SeedSequence(seed).spawn(n)``'s
children's ``generate_state(4, numpy.uint64)``, computed for all children together.

numpy's SeedSequence hashes its entropy (the root's, then the child's spawn key) into a
pool of four 32-bit words and draws the state from the pool (numpy/random/bit_generator.pyx,
after M. E. O'Neill's seed_seq_fe). Every child of one root hashes the same number of words
with the same constants in the same order, so the children's pools are computed as
arrays, one column per child, with numpy's wrapping uint32 arithmetic. :func:`child_states`
checks its first child against numpy's own and falls back to numpy's (child by child)
should they ever differ.
"""

from __future__ import annotations

import numpy as np

__all__ = ["child_states"]

_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_SHIFT = np.uint32(16)
_POOL = 4
_M32 = 0xFFFFFFFF


def _words(n: int) -> list[int]:
    """numpy's ``_int_to_uint32_array``: little-endian 32-bit words of n >= 0 (one for 0)."""
    out = [n & _M32]
    n >>= 32
    while n:
        out.append(n & _M32)
        n >>= 32
    return out


class _Hash:
    """seed_seq_fe's hashmix with its running constant (a scalar: the same for all)."""

    def __init__(self, init: int, mult: int) -> None:
        self.const, self.mult = init, mult

    def __call__(self, value: np.ndarray) -> np.ndarray:
        value = value ^ np.uint32(self.const)
        self.const = (self.const * self.mult) & _M32
        value = value * np.uint32(self.const)
        return value ^ (value >> _SHIFT)


def _mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    r = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
    return r ^ (r >> _SHIFT)


def _vectorized(entropy: int, n: int) -> np.ndarray:
    root = _words(entropy)
    if len(root) < _POOL:  # a spawn key is appended: the root's words are padded
        root += [0] * (_POOL - len(root))
    keys = np.arange(n, dtype=np.uint64)
    key_words = [(keys & _M32).astype(np.uint32)]
    if n and int(keys[-1]) > _M32:
        raise ValueError("more than 2**32 children")
    columns = [np.full(n, w, dtype=np.uint32) for w in root] + key_words
    with np.errstate(over="ignore"):
        h = _Hash(_INIT_A, _MULT_A)
        pool = [h(columns[i]) for i in range(_POOL)]
        for src in range(_POOL):
            for dst in range(_POOL):
                if src != dst:
                    pool[dst] = _mix(pool[dst], h(pool[src]))
        for src in range(_POOL, len(columns)):
            for dst in range(_POOL):
                pool[dst] = _mix(pool[dst], h(columns[src]))
        g = _Hash(_INIT_B, _MULT_B)
        state = np.empty((n, 8), dtype=np.uint32)
        for i in range(8):
            state[:, i] = g(pool[i % _POOL])
    return state.astype("<u4").view("<u8").astype(np.uint64)


def child_states(seed: int | None, n: int) -> np.ndarray:
    """(n, 4) uint64: child i's ``generate_state(4, numpy.uint64)`` of
    ``numpy.random.SeedSequence(seed).spawn(n)`` (``seed`` None: fresh entropy)."""
    root = np.random.SeedSequence(seed)
    entropy = root.entropy
    if n == 0:
        return np.zeros((0, 4), dtype=np.uint64)
    if isinstance(entropy, (int, np.integer)) and int(entropy) >= 0:
        states = _vectorized(int(entropy), n)
        check = np.random.SeedSequence(entropy, spawn_key=(0,)).generate_state(4, np.uint64)
        if np.array_equal(states[0], check):
            return states
    return np.array([c.generate_state(4, np.uint64) for c in root.spawn(n)], dtype=np.uint64)
