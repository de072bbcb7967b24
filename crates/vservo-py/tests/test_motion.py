"""estimate_motion and MotionEstimator: physics on the library's exact synthetic warps,
equality with `vservo motion --json`, bad input, the GIL, reference counts."""

import json
import math
import resource
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import vservo


def write_pgm(path, image):
    h, w = image.shape
    with open(path, "wb") as f:
        f.write(b"P5\n%d %d\n255\n" % (w, h))
        f.write(np.ascontiguousarray(image, dtype=np.uint8).tobytes())


def test_affine_recovers_the_similarity(similarity_640):
    a, b = similarity_640
    r = vservo.estimate_motion(a, b)
    s, th = 1.01, 0.01
    assert r.model == "affine" and r.converged
    assert r.origin == pytest.approx((319.5, 239.5), abs=1e-9)
    c1, c2, a1, a2, a3, a4 = r.params[:6]
    assert c1 == pytest.approx(1.5, abs=0.02) and c2 == pytest.approx(-1.0, abs=0.02)
    assert a1 == pytest.approx(s * math.cos(th) - 1, abs=5e-4)
    assert a2 == pytest.approx(-s * math.sin(th), abs=5e-4)
    assert a3 == pytest.approx(s * math.sin(th), abs=5e-4)
    assert a4 == pytest.approx(s * math.cos(th) - 1, abs=5e-4)
    assert set(r.parameters) == {"c1", "c2", "a1", "a2", "a3", "a4"}
    assert r.weights.shape == (480, 640) and r.weights.dtype == np.float32
    assert 0.0 <= r.weights.min() and r.weights.max() <= 1.0
    assert r.support_share > 0.9
    dx, dy = r.displacement(319.5, 239.5)
    assert (dx, dy) == pytest.approx((c1, c2))
    assert "MotionResult(model=\"affine\"" in repr(r)


def test_same_parameters_as_the_command(tmp_path, vservo_bin, similarity_640):
    a, b = similarity_640
    write_pgm(tmp_path / "a.pgm", a)
    write_pgm(tmp_path / "b.pgm", b)
    # `vservo motion` widens the cut-offs unless told not to; the library does not unless asked.
    for model, widening in [("constant", True), ("affine", True), ("quadratic", True), ("affine", False)]:
        flags = [] if widening else ["--no-cutoff-widening"]
        out = subprocess.run(
            [vservo_bin, "motion", str(tmp_path / "a.pgm"), str(tmp_path / "b.pgm"), "--model", model, "--json", *flags],
            check=True, capture_output=True, text=True,
        ).stdout
        cli = json.loads(out)
        r = vservo.estimate_motion(a, b, model=model, cutoff_widening=widening)
        names = ["c1", "c2", "a1", "a2", "a3", "a4", "q1", "q2"]
        # The same code on the same bytes: the same numbers, to the last bit JSON keeps.
        assert list(r.params) == [cli["params"][n] for n in names]
        assert list(r.origin) == cli["origin"]
        assert r.support_share == cli["support_share"]
        assert r.converged == cli["converged"]
        assert r.conditioning == cli["conditioning"]


def test_float32_gives_the_same_answer_as_uint8(translation_256):
    a, b = translation_256
    r8 = vservo.estimate_motion(a, b, model="constant")
    r32 = vservo.estimate_motion(a.astype(np.float32), b.astype(np.float32), model="constant")
    assert list(r8.params) == list(r32.params)
    assert r8.translation == pytest.approx((1.5, -1.0), abs=0.02)


def test_illumination_offset_is_estimated(translation_256):
    a, b = translation_256
    b2 = np.clip(b.astype(np.float32) + 10.0, 0, 255).astype(np.float32)
    r = vservo.estimate_motion(a.astype(np.float32), b2, model="constant", illumination=True)
    # I2(p + w(p)) + ζ ≈ I1(p): image 2 brighter by 10 → ζ ≈ -10.
    assert r.illumination == pytest.approx(-10.0, abs=0.3)
    assert r.translation == pytest.approx((1.5, -1.0), abs=0.03)
    assert vservo.estimate_motion(a, b, model="constant").illumination == 0.0


def test_mask_bool_and_uint8_agree_and_restrict_the_support(translation_256):
    a, b = translation_256
    m = np.zeros(a.shape, dtype=bool)
    m[40:200, 30:220] = True
    rb = vservo.estimate_motion(a, b, model="constant", mask=m)
    ru = vservo.estimate_motion(a, b, model="constant", mask=m.astype(np.uint8) * 255)
    assert list(rb.params) == list(ru.params)
    assert np.all(rb.weights[~m] == 0.0)
    # The origin defaults to the support's centre of gravity.
    assert rb.origin == pytest.approx(((30 + 219) / 2, (40 + 199) / 2))


def test_origin_and_levels_options(similarity_640):
    a, b = similarity_640
    r0 = vservo.estimate_motion(a, b, origin=(0.0, 0.0), levels=4)
    rc = vservo.estimate_motion(a, b)
    assert r0.origin == (0.0, 0.0) and r0.levels <= 4
    # The same motion about another origin: the same displacement everywhere.
    for u, v in [(0.0, 0.0), (600.0, 400.0)]:
        assert r0.displacement(u, v) == pytest.approx(rc.displacement(u, v), abs=0.02)


def test_sequence_reuses_the_pyramid_and_warm_starts():
    y, x = np.mgrid[0:160, 0:200]
    base = 128 + 40 * np.sin(0.21 * x + 0.05 * y) * np.cos(0.17 * y) + 20 * np.cos(0.13 * x - 0.11 * y)
    # np.roll moves content by +1 px in x each frame (exact for the interior).
    frames = [np.ascontiguousarray(np.roll(base, k, axis=1), dtype=np.float32) for k in range(5)]
    est = vservo.MotionEstimator(model="constant", levels=3)
    assert repr(est) == 'MotionEstimator(model="constant", illumination=False, levels=3, origin=None)'
    with pytest.raises(vservo.EstimationError, match="previous image"):
        est.estimate_next(frames[0])
    r = est.estimate(frames[0], frames[1])
    for f in frames[2:]:
        cold = vservo.estimate_motion(frames[0], frames[1], model="constant", levels=3)
        r = est.estimate_next(f, warm_start=r)
        assert r.translation == pytest.approx((1.0, 0.0), abs=0.02)
        assert r.translation == pytest.approx(cold.translation, abs=0.02)
    with pytest.raises(vservo.SizeMismatchError):
        est.estimate_next(np.zeros((100, 100), np.float32))


def test_cutoff_widening_is_an_option_with_the_same_motion(similarity_640):
    a, b = similarity_640
    plain = vservo.estimate_motion(a, b)
    widened = vservo.estimate_motion(a, b, cutoff_widening=True)
    assert widened.translation == pytest.approx(plain.translation, abs=0.01)
    assert vservo.MotionEstimator(cutoff_widening=True).cutoff_widening
    assert not vservo.MotionEstimator().cutoff_widening


def test_estimate_against_and_again_reuse_pyramids_with_the_fresh_estimates_numbers():
    y, x = np.mgrid[0:160, 0:200]
    base = 128 + 40 * np.sin(0.21 * x + 0.05 * y) * np.cos(0.17 * y) + 20 * np.cos(0.13 * x - 0.11 * y)
    frames = [np.ascontiguousarray(np.roll(base, k, axis=1), dtype=np.float32) for k in range(3)]
    est = vservo.MotionEstimator(model="constant", levels=3)
    with pytest.raises(vservo.EstimationError, match="previous pair"):
        est.estimate_again()
    with pytest.raises(vservo.EstimationError, match="previous image"):
        est.estimate_against(frames[1])
    est.estimate(frames[0], frames[1])
    # Image 1 kept: frame 0 against frame 2 is the fresh estimate of that pair, to the bit.
    against = est.estimate_against(frames[2])
    fresh = vservo.MotionEstimator(model="constant", levels=3).estimate(frames[0], frames[2])
    assert against.translation == fresh.translation
    assert against.translation == pytest.approx((2.0, 0.0), abs=0.02)
    # The same pair again over the left half only: as a fresh estimate with that mask.
    mask = np.zeros((160, 200), np.uint8)
    mask[:, :100] = 1
    again = est.estimate_again(mask=mask)
    masked = vservo.MotionEstimator(model="constant", levels=3).estimate(frames[0], frames[2], mask=mask)
    assert again.translation == masked.translation
    assert np.array_equal(again.weights, masked.weights)
    assert not again.weights[:, 100:].any() and again.weights[:, :100].any()


@pytest.mark.parametrize(
    "image, error, match",
    [
        ([[1, 2], [3, 4]], TypeError, "numpy.ndarray"),
        (np.zeros((64, 64), np.float64), TypeError, "uint8 or float32"),
        (np.zeros((64, 64), np.int16), TypeError, "uint8 or float32"),
        (np.zeros((2, 64, 64), np.uint8), ValueError, "2-D"),
        (np.zeros(64, np.uint8), ValueError, "2-D"),
        (np.zeros((64, 128), np.uint8)[:, ::2], ValueError, "C-contiguous"),
        (np.asfortranarray(np.zeros((64, 65), np.uint8)), ValueError, "C-contiguous"),
    ],
)
def test_bad_images_raise_clear_errors(image, error, match, translation_256):
    a, _ = translation_256
    with pytest.raises(error, match=match):
        vservo.estimate_motion(image, a[:64, :64].copy())
    with pytest.raises(error, match=match):
        vservo.estimate_motion(a[:64, :64].copy(), image)


def test_bad_options_and_library_errors(translation_256):
    a, b = translation_256
    with pytest.raises(TypeError, match="same dtype"):
        vservo.estimate_motion(a, b.astype(np.float32))
    with pytest.raises(ValueError, match="model"):
        vservo.estimate_motion(a, b, model="projective")
    with pytest.raises(vservo.InvalidParameterError, match="levels") as e:
        vservo.estimate_motion(a, b, levels=0)
    assert isinstance(e.value, ValueError) and isinstance(e.value, vservo.Error)
    with pytest.raises(vservo.InvalidParameterError, match="origin"):
        vservo.estimate_motion(a, b, origin=(float("nan"), 0.0))
    with pytest.raises(vservo.SizeMismatchError, match="256x256"):
        vservo.estimate_motion(a, b[:128].copy())
    with pytest.raises(vservo.SizeMismatchError, match="mask"):
        vservo.estimate_motion(a, b, mask=np.ones((10, 10), bool))
    with pytest.raises(TypeError, match="bool or uint8"):
        vservo.estimate_motion(a, b, mask=np.ones(a.shape, np.float32))
    flat = np.full((64, 64), 100, np.uint8)
    with pytest.raises(vservo.TooLittleTextureError) as e:
        vservo.estimate_motion(flat, flat)
    assert isinstance(e.value, vservo.MotionError)
    with pytest.raises(vservo.MotionError, match="support"):
        vservo.estimate_motion(a, b, mask=np.zeros(a.shape, bool))
    with pytest.raises(vservo.Error):
        vservo.estimate_motion(np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8))
    with pytest.raises(TypeError):
        vservo.MotionEstimator().estimate(a, b, warm_start="previous")


def test_the_gil_is_released_during_an_estimate():
    a, b = vservo.synthetic_pair(1920, 1080)
    window = {}

    def worker():
        window["enter"] = time.perf_counter()
        for _ in range(3):
            vservo.estimate_motion(a, b, model="quadratic")
        window["exit"] = time.perf_counter()

    t = threading.Thread(target=worker)
    ticks = []
    t.start()
    while t.is_alive():
        ticks.append(time.perf_counter())
    t.join()
    inside = [x for x in ticks if window["enter"] < x < window["exit"]]
    duration = window["exit"] - window["enter"]
    assert duration > 0.02
    # Held, the main thread could run only in the switch interval (5 ms) before the first
    # call; released, it runs throughout.
    assert inside and inside[-1] - inside[0] > 0.5 * duration


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def test_no_reference_leak_over_10000_calls():
    a, b = vservo.synthetic_pair(64, 64, rotate_and_scale=False)
    m = np.ones(a.shape, bool)
    for _ in range(500):
        vservo.estimate_motion(a, b, model="constant", mask=m)
    counts = (sys.getrefcount(a), sys.getrefcount(b), sys.getrefcount(m))
    before = rss_mb()
    est = vservo.MotionEstimator(model="constant")
    for _ in range(10_000):
        r = vservo.estimate_motion(a, b, model="constant", mask=m)
        r2 = est.estimate(a, b, mask=m, warm_start=r)
    del r, r2
    assert (sys.getrefcount(a), sys.getrefcount(b), sys.getrefcount(m)) == counts
    # 20 000 leaked results would hold 20 000 weight maps of 16 KiB: over 300 MB.
    assert rss_mb() - before < 20


def test_kept_results_keep_their_own_weights(translation_256):
    a, b = translation_256
    m1 = np.zeros(a.shape, bool)
    m1[:, :128] = True
    m2 = ~m1
    r1 = vservo.estimate_motion(a, b, model="constant", mask=m1)
    r2 = vservo.estimate_motion(a, b, model="constant", mask=m2)  # reuses r1's estimator
    r3 = vservo.estimate_motion(a, b, model="affine")  # another model: another estimator
    for r, m in [(r1, m1), (r2, m2)]:
        w = r.weights
        assert np.all(w[~m] == 0.0) and np.mean(w[m] > 0.2) > 0.9
        assert r.weights is w  # copied once
    assert r3.weights.min() >= 0 and np.mean(r3.weights > 0.2) > 0.9
    # A result's weights equal a fresh estimator's.
    fresh = vservo.MotionEstimator(model="constant").estimate(a, b, mask=m1)
    np.testing.assert_array_equal(fresh.weights, r1.weights)
