"""t_jam is measured after the contact: a jammed share before it (a cluster at rest in the
centre-of-mass frame before it is hit, or PIV noise) does not set it."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.analysis.jamming import jamming_time

JAMMED_FRACTION = 0.95


def test_a_jammed_share_before_contact_does_not_set_t_jam():
    t = np.arange(-5, 20) * 0.01
    share = np.clip(t / 0.1, 0.0, 1.0)  # reaches 0.95 at t = 0.095 after contact
    share[t < 0] = 1.0  # "jammed" before contact
    assert jamming_time(t, share, JAMMED_FRACTION) == pytest.approx(0.095)
