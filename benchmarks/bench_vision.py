"""Benchmark: vision in the loop. Render + detect per frame (visservo's windowed sub-pixel
centroid against the textbook OpenCV way: a full-frame colour threshold and cv2.moments),
with their accuracy, and a 60 s figure8 run with vision at 30 Hz against the same run
measured from the model's truth. Run: python benchmarks/bench_vision.py
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from visservo import camera, config, render, simulate, vision


def textbook_detect(img: np.ndarray) -> tuple[float, float] | None:
    mask = cv2.inRange(img, (200, 100, 0), (255, 180, 60))  # the marker's colour
    m = cv2.moments(mask, binaryImage=True)
    return None if m["m00"] == 0 else (m["m10"] / m["m00"], m["m01"] / m["m00"])


def frames(cam, n: int, rng) -> list[tuple[float, float, float, float, float]]:
    out = []
    for _ in range(n):
        col, row = rng.uniform(20, cam.width - 20), rng.uniform(20, cam.height - 20)
        X, Y = camera.image_to_world(cam, *camera.pixel_to_image(cam, col, row))
        out.append((float(X), float(Y), rng.uniform(-3, 3), col, row))
    return out


def time_detector(cam, poses, detect) -> tuple[float, float]:
    """(median ms for render + detect, max error px)."""
    ms, err = [], []
    for X, Y, th, col, row in poses:
        t0 = time.perf_counter()
        img = render.camera_frame(cam, X, Y, th)
        px = detect(img, (col + 3, row - 3))
        ms.append(1e3 * (time.perf_counter() - t0))
        err.append(np.hypot(px[0] - col, px[1] - row))
    return float(np.median(ms)), float(np.max(err))


def main() -> None:
    cfg = config.load("figure8", overrides=["vision.measurement=vision", "sim.control_rate=30",
                                            "controller.eps=0.006", "vision.pixel_noise=1"])
    cam = cfg.camera
    poses = frames(cam, 2000, np.random.default_rng(0))
    r = vision.marker_radius_px(cam)
    rows = [("visservo: window around the last detection", lambda im, g: vision.detect_marker(im, r, g)),
            ("visservo: coarse full-frame search first", lambda im, g: vision.detect_marker(im, r)),
            ("textbook: cv2.inRange + cv2.moments, full frame", lambda im, g: textbook_detect(im))]
    print("render + detect per 640x480 frame (median of 2000 random poses), target <= 3 ms")
    for name, det in rows:
        ms, err = time_detector(cam, poses, det)
        print(f"  {name:50s} {ms:6.3f} ms   max error {err:.3f} px")
    for meas in ("vision", "truth"):
        c = cfg.replace(vision={"measurement": meas})
        simulate.simulate(c, duration=1.0)  # compile / warm
        t0 = time.perf_counter()
        simulate.simulate(c, duration=60.0)
        wall = time.perf_counter() - t0
        print(f"figure8 60 s at 30 Hz, measured by {meas:6s}: {wall:6.3f} s = "
              f"{60 / wall:6.0f}x real time" + ("   target >= 50x" if meas == "vision" else ""))


if __name__ == "__main__":
    main()
