"""The replay buffer: flags kept apart, ring overwrite, reproducible sampling, round trip."""

from __future__ import annotations

import numpy as np
import pytest

from deepra.agents import ReplayBuffer


def _fill(buf: ReplayBuffer, n: int, start: int = 0) -> None:
    for i in range(start, start + n):
        o = np.full(3, i, dtype=np.float32)
        buf.add(
            o, np.array([i / 100]), float(i), o + 1, terminated=i % 7 == 0, truncated=i % 5 == 0
        )


def test_stores_terminated_and_truncated_apart():
    buf = ReplayBuffer(3, 1, 50, seed=0)
    _fill(buf, 50)
    i = np.arange(50)
    np.testing.assert_array_equal(buf.terminated, (i % 7 == 0).astype(np.float32))
    np.testing.assert_array_equal(buf.truncated, (i % 5 == 0).astype(np.float32))
    b = buf.sample(200)
    r = b.reward.numpy().astype(int)  # the reward is the index: check each row is one transition
    np.testing.assert_array_equal(b.terminated.numpy(), (r % 7 == 0).astype(np.float32))
    np.testing.assert_array_equal(b.truncated.numpy(), (r % 5 == 0).astype(np.float32))
    np.testing.assert_array_equal(b.obs.numpy()[:, 0], r)
    np.testing.assert_array_equal(b.next_obs.numpy()[:, 0], r + 1)


def test_ring_overwrites_the_oldest():
    buf = ReplayBuffer(3, 1, 10, seed=0)
    _fill(buf, 25)
    assert len(buf) == 10 and buf.pos == 5
    assert sorted(buf.reward.astype(int).tolist()) == list(range(15, 25))


def test_sampling_is_reproducible_and_survives_a_round_trip():
    a = ReplayBuffer(3, 1, 100, seed=3)
    _fill(a, 40)
    a.sample(8)
    b = ReplayBuffer(3, 1, 100, seed=99)
    b.load_state_dict(a.state_dict())
    for _ in range(3):
        x, y = a.sample(16), b.sample(16)
        for u, v in zip(x, y, strict=True):
            assert np.array_equal(u.numpy(), v.numpy())
    _fill(a, 5, 40)
    _fill(b, 5, 40)
    assert a.pos == b.pos == 45
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(3, 1, 50).load_state_dict(a.state_dict())


def test_empty_buffer_cannot_be_sampled():
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(3, 1, 10).sample(4)
