import numpy as np
import pytest

from dataengine import codecs


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.float16])
def test_depth_quantisation_range_ignores_invalid_pixels(dtype):
    depth = np.full((2, 3, 4), 7.0, dtype)        # invalid pixels hold a value outside the range
    valid = np.zeros(depth.shape, bool)
    depth[0, 1, 2], depth[1, 2, 3], depth[1, 0, 0] = 0.5, 2.25, 1.0
    valid[0, 1, 2] = valid[1, 2, 3] = valid[1, 0, 0] = True
    offset, step = codecs.depth_quantisation(depth, valid, "relative")
    assert (offset, offset + step * (codecs.Q_MAX - 1)) == pytest.approx((0.5, 2.25))
    offset, step = codecs.depth_quantisation(depth, valid, "metric")
    assert step == codecs.DEPTH_METRIC_STEP_M and offset == pytest.approx(0.5)


def test_depth_png_round_trip_within_half_a_step():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 2.0, (3, 8, 9)).astype(np.float32)
    valid = rng.random(depth.shape) > 0.2
    offset, step = codecs.depth_quantisation(depth, valid, "metric")
    got, got_valid = codecs.decode_depth_png(codecs.encode_depth_png(depth, valid, offset, step), 3,
                                             offset, step)
    np.testing.assert_array_equal(got_valid, valid)
    assert np.abs(got - depth)[valid].max() <= step / 2 + 1e-6
