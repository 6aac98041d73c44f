"""--frames / --num-frames: one rule for both, checked per clip; stored flow only for consecutive frames."""

import numpy as np
import pytest

from world_model.reconstruct.frame_select import frame_indices, parse_frames, select


def test_slices_and_lists_follow_python_and_the_loader():
    assert frame_indices(49, parse_frames("0:49:2"), None, "c").tolist() == list(range(0, 49, 2))
    assert frame_indices(10, parse_frames("7:"), None, "c").tolist() == [7, 8, 9]
    assert frame_indices(10, parse_frames("::4"), None, "c").tolist() == [0, 4, 8]
    assert frame_indices(10, parse_frames("0,5,9"), None, "c").tolist() == [0, 5, 9]
    assert frame_indices(10, None, 4, "c").tolist() == np.rint(np.linspace(0, 9, 4)).tolist()
    assert frame_indices(5, None, None, "c").tolist() == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("spec", ["1:2:3:4", "0:9:0", "x", "3,2", "-1,2", "1,1"])
def test_bad_specs_say_what_is_expected(spec):
    with pytest.raises(ValueError, match="--frames"):
        parse_frames(spec)


def test_selections_that_do_not_fit_the_clip_name_it():
    with pytest.raises(ValueError, match="sample k.*frame 12.*10 frames"):
        frame_indices(10, parse_frames("0,12"), None, "sample k")
    with pytest.raises(ValueError, match="selects no frame"):
        frame_indices(10, parse_frames("20:30"), None, "sample k")
    with pytest.raises(ValueError, match="--num-frames 11.*10 frames"):
        frame_indices(10, None, 11, "sample k")


def test_stored_flow_is_kept_only_for_consecutive_frames():
    T = 6
    job = {"depth": np.arange(T)[:, None, None] * np.ones((T, 2, 3)), "rgb": np.zeros((T, 2, 3, 3)),
           "normal": np.zeros((T, 2, 3, 3)), "T_world_cam": np.zeros((T, 4, 4)),
           "flow": np.ones((T, 2, 3, 2)), "flow_backward": None, "valid": None}
    cut = select(job, np.array([2, 3, 4]))
    assert cut["depth"][:, 0, 0].tolist() == [2, 3, 4] and cut["flow"].shape[0] == 3 and "flow_note" not in cut
    gap = select(job, np.array([0, 2, 4]))
    assert gap["depth"][:, 0, 0].tolist() == [0, 2, 4] and gap["flow"] is None
    assert "consecutive" in gap["flow_note"]
    assert select(job, np.arange(T)) is job
