"""What a run's files hold: run.csv, summary.json and the figures (matplotlib, Agg)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from visservo.camera import floor_footprint, image_to_world, pixel_to_image
from visservo.config import to_toml
from visservo.simulate import SimResult
from visservo.vision import stability_bound_eps

SETTLE_THRESHOLD = 1e-2


def settle_time(t: np.ndarray, e_norm: np.ndarray, threshold: float = SETTLE_THRESHOLD) -> float | None:
    """The time after which |e| stays below threshold (None if it never does)."""
    above = np.nonzero(~(e_norm < threshold))[0]
    if above.size == 0:
        return float(t[0])
    if above[-1] == t.size - 1:
        return None
    return float(t[above[-1] + 1])


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def summary(res: SimResult) -> dict:
    """Headline figures of a run, with the fully resolved config."""
    e_norm = res.e_norm
    out: dict = {
        "status": res.status,
        "message": res.message,
        "duration": float(res.t[-1]) if res.t.size else 0.0,
        "dt": res.dt,
        "control_period": res.control_period,
        "final_e_norm": float(e_norm[-1]),
        "final_e": [float(v) for v in res.e[-1]],
        "final_p": float(res["p"][-1]),
        "final_V": float(res["V"][-1]),
        "settle_time": settle_time(res.t, e_norm),
        "settle_threshold": SETTLE_THRESHOLD,
        "max_abs_v": float(np.max(np.abs(res["v"]))),
        "max_abs_omega": float(np.max(np.abs(res["omega"]))),
    }
    if res.has_world:
        dist = np.hypot(res["X"] - res["Xd"], res["Y"] - res["Yd"])
        out["final_world_distance"] = float(dist[-1])
        out["final_heading_error"] = wrap_angle(float(res["theta"][-1] - res["thetad"][-1]))
    c = res.config
    nud_max = float(np.max(np.abs(res["nud"])))
    out["reference_max_nud"] = nud_max  # Assumption 1 asks Vd >= this
    out["assumption1_holds"] = bool(c.controller.Vd >= nud_max)
    if res.control_period > 0 and c.controller.kind == "paper" and c.controller.switch == "sat":
        bound = stability_bound_eps(c.camera.d, c.controller.Vd, c.controller.k1,
                                    res.control_period)
        out["sat_eps_stability_bound"] = bound if math.isfinite(bound) else None
        out["sat_eps_above_bound"] = bool(c.controller.eps > bound)
    if res.frames is not None:
        out.update(vision_summary(res.frames))
    out.update(res.extra)
    out["config"] = res.config.to_dict()
    return out


def vision_summary(frames: dict[str, np.ndarray]) -> dict:
    """What vision saw: frames, frames without the robot, and the measurement error."""
    lost = frames["lost"]
    err = np.hypot(frames["col"] - frames["true_col"], frames["row"] - frames["true_row"])[~lost]
    out = {"vision_frames": int(lost.size), "vision_frames_lost": int(lost.sum()),
           "robot_out_of_view": bool(lost.any()),
           "robot_out_of_view_at_end": bool(lost[-1]) if lost.size else False,
           "measurement_error_px_median": float(np.median(err)) if err.size else None,
           "measurement_error_px_max": float(err.max()) if err.size else None}
    if lost.any():
        out["first_lost_at"] = float(frames["t"][lost][0])
    return out


def write_csv(res: SimResult, path: Path) -> None:
    names = res.columns()
    table = np.column_stack([res[n] for n in names])
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.10g")


def write_frames_csv(frames: dict[str, np.ndarray], path: Path) -> None:
    """Vision, one row per camera frame: the true and the measured (used) centroid, pixels."""
    names = ["t", "true_col", "true_row", "col", "row", "lost"]
    table = np.column_stack([frames[n].astype(float) for n in names])
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.8g")


def write_summary(res: SimResult, path: Path) -> dict:
    s = summary(res)
    path.write_text(json.dumps(s, indent=2) + "\n")
    return s


def _title(res: SimResult) -> str:
    c = res.config
    law = f"k1={c.controller.k1:g}, k2={c.controller.k2:g}, Vd={c.controller.Vd:g}, " \
          f"s={c.controller.switch}"
    rate = "continuous" if c.sim.control_rate <= 0 else f"{c.sim.control_rate:g} Hz"
    return f"{c.sim.mode} mode, d={c.camera.d:.3g}, theta0={c.camera.theta0:g}, {law}, {rate}"


def write_figures(res: SimResult, out_dir: Path) -> list[Path]:
    """The paper's Figs. 2-9 (errors, p, inputs, V) and, in physical mode, the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    t = res.t
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    labels = {"e1": "$e_1$", "e2": "$e_2$", "e3": "$e_3$ (rad)", "p": "$p$"}
    for ax, (name, label) in zip(axes, labels.items(), strict=True):
        ax.plot(t, res[name], lw=1.2)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Tracking errors and the law's state p\n" + _title(res), fontsize=10)
    paths.append(_save(fig, out_dir / "errors.png"))

    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    axes[0].plot(t, res["v"], lw=0.8, label=r"$\nu$ (robot)")
    axes[0].plot(t, res["nud"], lw=1.2, ls="--", label=r"$\nu_d$ (reference)")
    axes[0].set_ylabel("v (m/s)")
    axes[1].plot(t, res["omega"], lw=0.8, label=r"$\omega$ (robot)")
    axes[1].plot(t, res["omegad"], lw=1.2, ls="--", label=r"$\omega_d$ (reference)")
    axes[1].set_ylabel(r"$\omega$ (rad/s)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("Control inputs\n" + _title(res), fontsize=10)
    paths.append(_save(fig, out_dir / "inputs.png"))

    fig, ax = plt.subplots(figsize=(9, 4))
    V = np.where(res["V"] > 0, res["V"], np.nan)
    ax.semilogy(t, V, lw=1.2, label=r"$V = \frac{1}{2}(e_1^2+e_2^2+e_3^2+p^2)$")
    ax.semilogy(t, res.e_norm, lw=1.0, alpha=0.7, label="|e|")
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Lyapunov function (log scale)\n" + _title(res), fontsize=10)
    paths.append(_save(fig, out_dir / "lyapunov.png"))

    if res.has_world:
        paths += _path_figures(res, out_dir, plt)
    return paths


def _path_figures(res: SimResult, out_dir: Path, plt) -> list[Path]:
    cam = res.config.camera
    fig, ax = plt.subplots(figsize=(8, 6.5))
    foot = floor_footprint(cam)
    ax.fill(foot[:, 0], foot[:, 1], color="0.93", zorder=0, label="camera field of view")
    ox, oy = image_to_world(cam, 0.0, 0.0)
    ax.plot(ox, oy, "k+", ms=12, label="image origin O1 on the floor")
    ax.plot(cam.px, cam.py, "kx", ms=8, label="C (optical axis)")
    ax.plot(res["Xd"], res["Yd"], color="tab:orange", lw=2.2, alpha=0.8, label="reference")
    ax.plot(res["X"], res["Y"], color="tab:blue", lw=1.2, label="robot")
    ax.plot(res["X"][0], res["Y"][0], "o", color="tab:blue", label="robot start")
    ax.plot(res["Xd"][0], res["Yd"][0], "o", color="tab:orange", label="reference start")
    ax.set_aspect("equal")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("World paths (top view)\n" + _title(res), fontsize=10)
    paths = [_save(fig, out_dir / "world.png")]

    fig, ax = plt.subplots(figsize=(8, 6.5))
    cu, cv = pixel_to_image(cam, np.array([0, cam.width, cam.width, 0, 0]),
                            np.array([0, 0, cam.height, cam.height, 0]))
    ax.plot(cu, cv, color="0.3", lw=1, label=f"image border ({cam.width}x{cam.height})")
    ax.plot(0, 0, "k+", ms=12, label="image origin O1")
    ax.plot(cam.oc1, cam.oc2, "kx", ms=8, label="Oc")
    ax.plot(res["md1"], res["md2"], color="tab:orange", lw=2.2, alpha=0.8, label="reference")
    ax.plot(res["m1"], res["m2"], color="tab:blue", lw=1.2, label="robot")
    ax.set_aspect("equal")
    ax.set_xlabel("u (normalised)")
    ax.set_ylabel("v (normalised)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("Paths in the image plane\n" + _title(res), fontsize=10)
    paths.append(_save(fig, out_dir / "image.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def write_video(res: SimResult, path: Path, fps: float = 25.0, speed: float = 1.0) -> Path:
    """The camera view of the run as an MP4 (OpenCV's mp4v), fps frames per second."""
    import cv2

    from visservo.camera import world_to_image
    from visservo.references import lap_time, path_points, reference_from_config
    from visservo.render import CameraView, background, render_camera_view

    cam = res.config.camera
    ref = reference_from_config(res.config.reference, cam)
    lap = lap_time(ref)
    xy = path_points(ref, lap if math.isfinite(lap) else float(res.t[-1]), 300)
    path_m = np.stack(world_to_image(cam, xy[:, 0], xy[:, 1]), axis=1)
    bg = background(cam, path_m)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps,
                             (cam.width, cam.height))
    m = np.stack([res["m1"], res["m2"]], axis=1)
    md = np.stack([res["md1"], res["md2"]], axis=1)
    trail = max(1, int(10.0 / max(res.config.sim.record_dt, 1e-3)))
    for t in np.arange(res.t[0], res.t[-1], speed / fps):
        i = int(np.searchsorted(res.t, t))
        view = CameraView(robot=(m[i, 0], m[i, 1], res["x3"][i]),
                          ghost=(md[i, 0], md[i, 1], res["xd3"][i]),
                          robot_trail=m[max(0, i - trail):i + 1:5],
                          ghost_trail=md[max(0, i - trail):i + 1:5], path=path_m,
                          t=float(res.t[i]), e_norm=float(res.e_norm[i]))
        writer.write(render_camera_view(cam, view, bg)[:, :, ::-1])  # cv2 wants BGR
    writer.release()
    return path


def write_all(res: SimResult, out_dir: Path, figures: bool = True, video: bool = False) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    write_csv(res, out_dir / "run.csv")
    (out_dir / "config.toml").write_text(to_toml(res.config))  # --config takes it back
    if video and res.has_world:
        write_video(res, out_dir / "camera.mp4")
    if res.frames is not None:
        write_frames_csv(res.frames, out_dir / "frames.csv")
    s = write_summary(res, out_dir / "summary.json")
    if figures:
        write_figures(res, out_dir)
    return s
