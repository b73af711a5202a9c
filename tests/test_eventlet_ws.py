import numpy as np
import pytest

from server.eventlet_ws import apply_mask, eventlet_apply_mask


@pytest.mark.parametrize("length", [0, 1, 3, 4, 5, 1016, 20001])
@pytest.mark.parametrize("offset", [0, 1, 2, 3, 7])
def test_same_bytes_as_eventlet(length, offset):
    rng = np.random.default_rng(length + offset)
    data = rng.bytes(length)
    mask = tuple(int(x) for x in rng.integers(0, 256, 4))
    assert apply_mask(data, mask, length, offset) == eventlet_apply_mask(data, mask, length, offset)
    assert apply_mask(bytearray(data), mask) == eventlet_apply_mask(data, mask)
