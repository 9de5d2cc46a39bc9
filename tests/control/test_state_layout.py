"""StateLayout: parts stored in order with the sizes worked out by hand."""

import numpy as np
import pytest

from drake_vic.control.state_layout import StateLayout


def test_parts_indices_and_views_by_hand():
    layout = StateLayout(T=(), K=6, W=(2, 3), n=())
    assert layout.size == 1 + 6 + 6 + 1
    assert layout.T == 0 and layout.n == 13
    assert layout.K == slice(1, 7) and layout["W"] == slice(7, 13)
    assert layout.names == ("T", "K", "W", "n")
    assert layout.span("K", "W") == slice(1, 13) and layout.span("T", "n") == slice(0, 14)
    x = np.arange(14.0)
    W = layout.view(x, "W")
    np.testing.assert_array_equal(W, [[7, 8, 9], [10, 11, 12]])
    W[1, 2] = -1.0  # a view: the write lands in x
    assert x[12] == -1.0
    layout.view(x, "T")[...] = 5.0
    assert x[0] == 5.0


def test_bad_names_and_sizes():
    layout = StateLayout(a=2)
    with pytest.raises(AttributeError, match="no part 'b'"):
        layout.b
    with pytest.raises(ValueError, match="sizes >= 0"):
        StateLayout(a=-1)
    with pytest.raises(ValueError, match="taken by the layout"):
        StateLayout(span=2)
    with pytest.raises(ValueError, match="stored before"):
        StateLayout(a=1, b=1).span("b", "a")
