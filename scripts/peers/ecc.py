#!/usr/bin/env python3
"""OpenCV's ECC image alignment (affine, multiscale, one thread) against `vservo motion` on
real photographs under a known affine warp, timed in the same run.

Not run in CI. Needs numpy and opencv-contrib-python-headless, e.g.

    python3 -m venv /tmp/peers-venv && /tmp/peers-venv/bin/pip install numpy opencv-contrib-python-headless
    cargo build --release -p vservo-cli
    /tmp/peers-venv/bin/python scripts/peers/ecc.py --repeat 50

The pairs are those of `vservo bench`'s `motion/photo-affine/*` cases (`photo_pair` in
crates/vservo-cli/src/cmd/motion.rs), built here the same way: each photo of the shared data
folder (`$VSERVO_DATA`, else ../shared/data) as a continuous image (its luma convolved with
a Gaussian of sigma 0.7 photo pixels, 7 taps, normalised), viewed as a 256x256 crop at the
photo's scale and at 640x480 (magnified where the photo is smaller); image 2 shows it moved
by the known affine motion d(p) = c + M (p - centre), c = (1.3, -0.8),
M = [[0.01, -0.012], [0.008, -0.005]], so I2(p + d(p)) = I1(p); Gaussian noise sigma = 2
(numpy's generator, seeds 1 and 2, so not the same noise as the bench) and 8-bit rounding.

For each pair, in one process and one run, alternating:
- `vservo motion I1 I2 --json --repeat N` (affine; both pyramids included, PNG decoding not;
  the cut-offs widened, `vservo motion`'s default, `MotionConfig::cutoff_widening`):
  the median of N estimates, with and without the interpolation-bias correction;
- OpenCV: `cv2.findTransformECCMultiScale` (OpenCV >= 5; its default parameters: 4 levels,
  50 iterations or 1e-6 per level, Gaussian filter 5, affine) when it exists, else a
  pyramid of `findTransformECC` (4 levels, the same criteria); `cv2.setNumThreads(1)`;
  the median of N calls.
It prints per pair both times (the median, and the fastest of all runs), their ratios
(ECC / vservo) and the mean end-point error over
the frame of each estimate against the known motion; `--out FILE.md` writes the table too.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

PHOTOS = ["astronaut.png", "brick.png", "coffee.png", "grass.png", "hubble_deep_field.jpg"]
SIZES = [(256, 256), (640, 480)]
# d(p) = C + M (p - centre)
C = np.array([1.3, -0.8])
M = np.array([[0.01, -0.012], [0.008, -0.005]])


def data_dir() -> Path | None:
    candidates = []
    if os.environ.get("VSERVO_DATA"):
        candidates.append(Path(os.environ["VSERVO_DATA"]))
    here = Path(__file__).resolve().parent
    candidates += [Path("../shared/data"), Path("../../shared/data"), here / "../../../shared/data"]
    return next((d for d in candidates if d.is_dir()), None)


def sample(photo: np.ndarray, x: np.ndarray, y: np.ndarray, sigma: float = 0.7) -> np.ndarray:
    """The continuous image T at photo coordinates (x, y): Gaussian-weighted mean of 7x7 pixels."""
    sh, sw = photo.shape
    cx, cy = np.round(x).astype(np.int64), np.round(y).astype(np.int64)
    acc = np.zeros(x.shape)
    gx = [np.exp(-((cx + i - 3) - x) ** 2 / (2 * sigma * sigma)) for i in range(7)]
    gy = [np.exp(-((cy + j - 3) - y) ** 2 / (2 * sigma * sigma)) for j in range(7)]
    norm = sum(gx) * sum(gy)
    for j in range(7):
        jj = np.clip(cy + j - 3, 0, sh - 1)
        for i in range(7):
            ii = np.clip(cx + i - 3, 0, sw - 1)
            acc += gx[i] * gy[j] * photo[jj, ii]
    return acc / norm


def make_pair(photo: np.ndarray, w: int, h: int):
    sh, sw = photo.shape
    k = min(1.0, (sw - 24) / w, (sh - 24) / h)
    ou, ov = (sw - 1 - k * (w - 1)) / 2, (sh - 1 - k * (h - 1)) / 2
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    # A(p) = p + C + M (p - centre); its inverse q -> p: (I + M)(p - centre) = q - centre - C.
    inv = np.linalg.inv(np.eye(2) + M)
    qx, qy = u - centre[0] - C[0], v - centre[1] - C[1]
    px = inv[0, 0] * qx + inv[0, 1] * qy + centre[0]
    py = inv[1, 0] * qx + inv[1, 1] * qy + centre[1]
    a = sample(photo, ou + k * u, ov + k * v)
    b = sample(photo, ou + k * px, ov + k * py)
    a += np.random.default_rng(1).normal(0.0, 2.0, a.shape)
    b += np.random.default_rng(2).normal(0.0, 2.0, b.shape)
    to8 = lambda img: np.clip(np.round(img), 0, 255).astype(np.uint8)
    return to8(a), to8(b)


def epe(field, w: int, h: int) -> float:
    """Mean end-point error over the frame of a displacement field (dx, dy)(u, v) against d."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    tx = C[0] + M[0, 0] * (u - centre[0]) + M[0, 1] * (v - centre[1])
    ty = C[1] + M[1, 0] * (u - centre[0]) + M[1, 1] * (v - centre[1])
    dx, dy = field(u, v)
    return float(np.mean(np.hypot(dx - tx, dy - ty)))


def run_vservo(binary: str, p1: Path, p2: Path, repeat: int, correction: bool):
    cmd = [binary, "motion", str(p1), str(p2), "--json", "--repeat", str(repeat)]
    if not correction:
        cmd.append("--no-bias-correction")
    out = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    o, p = out["origin"], out["params"]
    field = lambda u, v: (
        p["c1"] + p["a1"] * (u - o[0]) + p["a2"] * (v - o[1]),
        p["c2"] + p["a3"] * (u - o[0]) + p["a4"] * (v - o[1]),
    )
    times = out["time_ms"]
    return (times["median"], times["min"]), field, out.get("passes_per_level")


def ecc_multiscale(a: np.ndarray, b: np.ndarray):
    """The affine warp W with b(W p) ~ a(p), OpenCV's multiscale ECC (or a pyramid of it)."""
    warp = np.eye(2, 3, dtype=np.float32)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-6)
    if hasattr(cv2, "findTransformECCMultiScale"):
        params = cv2.ECCParameters()
        params.motionType = cv2.MOTION_AFFINE
        _, warp = cv2.findTransformECCMultiScale(a, b, warp, params)
        return warp
    levels = 4
    pa, pb = [a], [b]
    for _ in range(levels - 1):
        pa.append(cv2.pyrDown(pa[-1]))
        pb.append(cv2.pyrDown(pb[-1]))
    warp[:, 2] /= 2 ** (levels - 1)
    for level in range(levels - 1, -1, -1):
        _, warp = cv2.findTransformECC(pa[level], pb[level], warp, cv2.MOTION_AFFINE, criteria, None, 5)
        if level > 0:
            warp[:, 2] *= 2
    return warp


def run_ecc(a, b, repeat: int):
    times = []
    warp = None
    for _ in range(repeat):
        t = time.perf_counter()
        warp = ecc_multiscale(a, b)
        times.append((time.perf_counter() - t) * 1e3)
    field = lambda u, v: (
        warp[0, 0] * u + warp[0, 1] * v + warp[0, 2] - u,
        warp[1, 0] * u + warp[1, 1] * v + warp[1, 2] - v,
    )
    return (statistics.median(times), min(times)), field


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--vservo", default="target/release/vservo", help="the vservo binary")
    parser.add_argument("--repeat", type=int, default=30, help="timed runs per method and pair")
    parser.add_argument("--rounds", type=int, default=2, help="alternations of vservo and ECC per pair")
    parser.add_argument("--out", type=Path, help="also write the table (markdown) here")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    directory = data_dir()
    if directory is None:
        print("shared data folder not found ($VSERVO_DATA or ../shared/data): nothing to do")
        return 0
    ecc_name = "findTransformECCMultiScale" if hasattr(cv2, "findTransformECCMultiScale") else "pyramid of findTransformECC"
    header = (
        f"OpenCV {cv2.__version__} ({ecc_name}, affine, 1 thread) vs `{args.vservo} motion` (affine), "
        f"medians of {args.repeat} runs, best of {args.rounds} alternating rounds, and the fastest "
        "single run (under load the median counts preempted runs, the minimum the fewest); "
        "EPE = mean end-point error over the frame against the known motion, px"
    )
    print(header)
    rows = [
        "| pair | vservo ms | ECC ms | ECC / vservo | vservo ms, min | ECC ms, min | ECC / vservo, mins | vservo EPE | vservo EPE, no bias correction | ECC EPE | vservo passes per level (0 first) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    print(rows[0])
    print(rows[1])
    with tempfile.TemporaryDirectory() as tmp:
        for name in PHOTOS:
            path = directory / name
            if not path.is_file():
                print(f"{path}: not found, skipped")
                continue
            photo = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).astype(np.float64)
            for w, h in SIZES:
                a, b = make_pair(photo, w, h)
                p1, p2 = Path(tmp) / "i1.png", Path(tmp) / "i2.png"
                cv2.imwrite(str(p1), a)
                cv2.imwrite(str(p2), b)
                tv, te = [], []
                for _ in range(args.rounds):
                    t, field, passes = run_vservo(args.vservo, p1, p2, args.repeat, True)
                    tv.append(t)
                    t, efield = run_ecc(a, b, args.repeat)
                    te.append(t)
                try:
                    _, off_field, _ = run_vservo(args.vservo, p1, p2, 1, False)
                    off = f"{epe(off_field, w, h):.4f}"
                except subprocess.CalledProcessError:
                    off = "n/a"  # a vservo without --no-bias-correction
                vt, et = min(t[0] for t in tv), min(t[0] for t in te)
                vm, em = min(t[1] for t in tv), min(t[1] for t in te)
                row = (
                    f"| {Path(name).stem} {w}x{h} | {vt:.3f} | {et:.3f} | {et / vt:.1f} | "
                    f"{vm:.3f} | {em:.3f} | {em / vm:.1f} | "
                    f"{epe(field, w, h):.4f} | {off} | {epe(efield, w, h):.4f} | "
                    f"{' '.join(str(p) for p in passes or [])} |"
                )
                rows.append(row)
                print(row, flush=True)
    if args.out:
        args.out.write_text(header + "\n\n" + "\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
