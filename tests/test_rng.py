import numpy as np

from pourgen.rng import derive_seed, generator


def test_same_key_same_stream():
    a = generator(7, "render", "cup-bowl-f60-slow", 3).random(5)
    b = generator(7, "render", "cup-bowl-f60-slow", 3).random(5)
    assert np.array_equal(a, b)


def test_streams_differ_by_seed_and_key():
    base = generator(7, "render", "x", 3).random(8)
    for other in (generator(8, "render", "x", 3), generator(7, "render", "x", 4),
                  generator(7, "render", "y", 3), generator(7, "simulate", "x", 3)):
        assert not np.array_equal(base, other.random(8))


def test_key_parts_do_not_run_together():
    assert not np.array_equal(generator(0, "ab", "c").random(4), generator(0, "a", "bc").random(4))
    assert not np.array_equal(generator(0, 1, 23).random(4), generator(0, 12, 3).random(4))


def test_known_values_are_pinned():
    # Pinned: a change to key derivation would silently change every dataset's renders.
    assert derive_seed(0, "job", 1) == 5447535023037275082
    assert generator(5, "render", "cup", 2).integers(0, 1000, 4).tolist() == [604, 375, 897, 245]
