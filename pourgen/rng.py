"""Per-job random generators derived from one seed.

Every sampler in pourgen takes a ``numpy.random.Generator`` explicitly; none uses a
global state. A job's generator is derived from the dataset seed and the job's key
(e.g. ``("render", "cup-bowl-f60-slow", 3)``), so any job can be redone alone and comes
out the same, whatever ran before it or in parallel.
"""

from __future__ import annotations

import hashlib

import numpy as np


def _key_words(part: object) -> list[int]:
    """A stable list of 32-bit words for one part of a job key (str, int, ...)."""
    if isinstance(part, (int, np.integer)) and not isinstance(part, bool):
        value = int(part)
        if value < 0:
            raise ValueError(f"job key integers must be >= 0, got {value}")
        words = []
        while True:
            words.append(value & 0xFFFFFFFF)
            value >>= 32
            if not value:
                return words
    digest = hashlib.sha256(repr(part).encode("utf-8")).digest()
    return [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]


def seed_sequence(seed: int, *job_key: object) -> np.random.SeedSequence:
    """The SeedSequence of job ``job_key`` under dataset seed ``seed``."""
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    spawn_key: list[int] = []
    for part in job_key:
        words = _key_words(part)
        # Length-prefix each part so ("ab", "c") and ("a", "bc") never collide.
        spawn_key.append(len(words))
        spawn_key.extend(words)
    return np.random.SeedSequence(int(seed), spawn_key=tuple(spawn_key))


def generator(seed: int, *job_key: object) -> np.random.Generator:
    """A fresh PCG64 generator for job ``job_key`` under dataset seed ``seed``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, *job_key)))


def derive_seed(seed: int, *job_key: object) -> int:
    """A 63-bit integer seed for libraries that take plain ints (torch, taichi)."""
    return int(seed_sequence(seed, *job_key).generate_state(2, np.uint64)[0] >> np.uint64(1))
