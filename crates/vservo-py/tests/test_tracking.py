"""The tracker from Python: the library's own doc example (a textured block moving 1 px a
frame over a flat background), bad input."""

import numpy as np
import pytest

import vservo


def block_frames(n=12, width=160, height=120):
    v, u = np.mgrid[0:40, 0:40]
    texture = (60 + (u * 37 + (v + 40) * 91 + (u * (v + 40)) % 13 * 17) % 140).astype(np.uint8)
    frames = np.full((n, height, width), 128, np.uint8)
    for k in range(n):
        x0 = 50 + k
        frames[k, 40:80, x0 : x0 + 40] = texture
    return frames


def test_detects_and_tracks_a_moving_block():
    tracker = vservo.Tracker(200.0, 160, 120, min_area=50)
    updates = [tracker.update(f, k / 25.0) for k, f in enumerate(block_frames())]
    assert updates[0].state == "detecting"
    # A detected track is confirming until it has moved 2 px (at 1 px a frame, 2 frames).
    started = [u for u in updates if u.started]
    assert started and started[0].state == "confirming"
    tracking = [u for u in updates if u.state == "tracking"]
    assert tracking and started[0].frame < tracking[0].frame <= started[0].frame + 3
    # The block's centre is at u = 50 + 11 + 19.5, v = 59.5 in the last frame.
    assert updates[-1].centre == pytest.approx((80.5, 59.5), abs=1.0)
    assert tracker.centre == updates[-1].centre
    # 1 px a frame at 25 frames a second, focal 200 px: ṡx = 25 / 200 normalized units/s.
    assert updates[-1].image_velocity[0] == pytest.approx(0.125, rel=0.05)
    assert updates[-1].motion_params[0] == pytest.approx(1.0, abs=0.05)
    support = tracker.support
    assert support.dtype == np.bool_ and support.shape == (120, 160) and support.any()
    assert "TrackUpdate(frame=11" in repr(updates[-1])


def test_track_a_sequence_and_an_initial_region():
    frames = block_frames()
    updates = vservo.Tracker(200.0, 160, 120, min_area=50).track(frames)
    assert [u.frame for u in updates] == list(range(len(frames)))
    given = vservo.Tracker(200.0, 160, 120, initial_region=(50, 40, 40, 40)).track(list(frames))
    assert given[0].state == "tracking" and given[0].started
    assert given[-1].centre == pytest.approx((80.5, 59.5), abs=1.0)


def test_bad_frames_raise():
    tracker = vservo.Tracker(200.0, 160, 120)
    with pytest.raises(TypeError, match="uint8"):
        tracker.update(np.zeros((120, 160), np.float32), 0.0)
    with pytest.raises(vservo.SizeMismatchError, match="160x120"):
        tracker.update(np.zeros((100, 100), np.uint8), 0.0)
    tracker.update(np.zeros((120, 160), np.uint8), 0.0)
    with pytest.raises(vservo.InvalidParameterError, match="time stamp"):
        tracker.update(np.zeros((120, 160), np.uint8), 0.0)
    with pytest.raises(vservo.InvalidParameterError):
        tracker.update(np.zeros((120, 160), np.uint8), 1.0, camera_rotation=(float("nan"), 0.0))
    with pytest.raises(ValueError, match="model"):
        vservo.Tracker(200.0, 160, 120, model="rigid")
    with pytest.raises(vservo.InvalidParameterError):
        vservo.Tracker(-1.0, 160, 120)
    with pytest.raises(ValueError, match="times"):
        vservo.Tracker(200.0, 160, 120).track(block_frames(3), times=[0.0])


def test_defaults_are_the_track_commands_and_growth_is_an_option():
    """`vservo track`'s tracker: the support grown to the whole block (its eroded rim taken
    back from the motion's evidence), unless growth=False (the command's --no-growth)."""
    frames = block_frames(n=20)
    areas = {}
    for name, kwargs in [("default", {}), ("grown", {"growth": True}), ("kept", {"growth": False})]:
        tracker = vservo.Tracker(200.0, 160, 120, **kwargs)
        updates = tracker.track(frames)
        assert updates[-1].state == "tracking", name
        # The block's centre is at u = 50 + 19 + 19.5, v = 59.5 in the last frame.
        assert updates[-1].centre == pytest.approx((88.5, 59.5), abs=1.0), name
        support = tracker.support
        # Inside the block's 40x40 pixels (and the pixel it moved by).
        v, u = np.nonzero(support)
        assert u.min() >= 68 and u.max() <= 109 and v.min() >= 39 and v.max() <= 80, name
        areas[name] = int(support.sum())
    assert areas["default"] == areas["grown"]
    # Erosion takes 2 px off each side of the detected block: the growth puts them back.
    assert areas["grown"] > areas["kept"] + 150, areas
    assert vservo.Tracker(200.0, 160, 120, region_refinement=False).track(frames)[-1].state == "tracking"
