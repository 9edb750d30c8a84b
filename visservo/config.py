"""Run configuration: five sections of validated parameters, TOML presets and overrides.

Every check on a value lives here, so the CLI, config files and the web app reject the
same things with the same one-line message (a ``ConfigError``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import tomllib

PRESET_PACKAGE = "visservo.presets"


class ConfigError(ValueError):
    """A bad configuration value; its message is one line naming the key."""


def spec(default: Any, *, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False, choices: tuple[str, ...] | None = None,
         integer: bool = False, help: str = "") -> Any:
    """A dataclass field with its allowed range and a help text (a bool default: a switch)."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices,
            "integer": integer, "boolean": isinstance(default, bool), "help": help}
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class CameraConfig:
    """The fixed ceiling camera (eq. 1), in normalised image coordinates."""

    d: float = spec(1 / 3, lo=0.0, lo_open=True, hi=100.0,
                    help="alpha1 = d = 1/H per metre (H: camera height, m)")
    alpha_ratio: float = spec(1.0, lo=0.0, lo_open=True, hi=100.0,
                              help="alpha2/alpha1 (the paper assumes 1)")
    theta0: float = spec(0.0, lo=-2 * math.pi, hi=2 * math.pi,
                         help="angle from the world X axis to the image u axis, rad")
    px: float = spec(0.0, lo=-1e3, hi=1e3, help="C: where the optical axis meets the floor, X (m)")
    py: float = spec(0.0, lo=-1e3, hi=1e3, help="C, Y (m)")
    oc1: float = spec(0.0, lo=-1e3, hi=1e3, help="Oc: the optical axis in the image frame, u")
    oc2: float = spec(0.0, lo=-1e3, hi=1e3, help="Oc, v")
    width: int = spec(640, lo=16, hi=4096, integer=True, help="image width, pixels")
    height: int = spec(480, lo=16, hi=4096, integer=True, help="image height, pixels")
    fov_deg: float = spec(60.0, lo=1.0, hi=170.0, help="horizontal field of view, degrees")
    d_amplitude: float = spec(0.0, lo=0.0, hi=0.9,
                              help="a camera moving up and down: d(t) = d (1 + a sin(2 pi t / T))")
    d_period: float = spec(10.0, lo=0.1, hi=1e4, help="period T of that motion, s")

    @property
    def alpha1(self) -> float:
        return self.d

    @property
    def alpha2(self) -> float:
        return self.d * self.alpha_ratio

    @property
    def height_m(self) -> float:
        """Camera height above the floor, H = 1/d."""
        return 1.0 / self.d

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(self.fov_deg) / 2)


@dataclass(frozen=True)
class ControllerConfig:
    """The law (15) and its actuator limits."""

    kind: str = spec("paper", choices=("paper", "kanayama", "adaptive"),
                     help="control law: paper (15), kanayama (Kanayama et al. 1990 through an "
                          "assumed calibration) or adaptive (depth-compensating, model.md §6)")
    k1: float = spec(3.0, lo=0.0, lo_open=True, hi=1e4, help="gain on e1 in nu")
    k2: float = spec(2.0, lo=0.0, lo_open=True, hi=1e4, help="damping of p")
    Vd: float = spec(0.8, lo=0.0, hi=1e3, help="known bound on |nu_d| (Assumption 1)")
    p0: float = spec(0.0, lo=-1e3, hi=1e3, help="initial state p(0) of the dynamic law")
    switch: str = spec("sat", choices=("sgn", "sat", "tanh"),
                       help="s(e1): sgn (the paper), sat(e1/eps) or tanh(e1/eps)")
    eps: float = spec(3e-3, lo=0.0, lo_open=True, hi=10.0, help="boundary layer of sat/tanh")
    v_max: float = spec(0.0, lo=0.0, hi=1e3, help="|v| limit, m/s (0: none)")
    omega_max: float = spec(0.0, lo=0.0, hi=1e3, help="|omega| limit, rad/s (0: none)")
    kx: float = spec(10.0, lo=0.0, hi=1e4, help="kanayama: Kx, 1/s")
    ky: float = spec(64.0, lo=0.0, hi=1e4, help="kanayama: Ky, 1/m^2")
    ktheta: float = spec(16.0, lo=0.0, hi=1e4, help="kanayama: Ktheta, 1/m")
    d_hat_scale: float = spec(1.0, lo=0.0, lo_open=True, hi=100.0,
                              help="kanayama: assumed d_hat as a multiple of the true d (1: calibrated)")
    theta0_hat_error: float = spec(0.0, lo=-math.pi, hi=math.pi,
                                   help="error delta of the 'known' theta0 used by the "
                                        "transform (and by kanayama), rad")
    gamma: float = spec(20.0, lo=0.0, lo_open=True, hi=1e4, help="adaptive: adaptation gain")
    theta_hat0: float = spec(1.0, lo=-1e3, hi=1e3, help="adaptive: initial estimate of 1/d")


@dataclass(frozen=True)
class ReferenceConfig:
    """The reference robot: a world path with its speed and turn rate in closed form."""

    kind: str = spec("figure8", choices=("constant", "circle", "figure8", "recorded"),
                     help="constant (nu_d, omega_d), circle, figure8, or recorded (file)")
    file: str = spec("", help="recorded: a recording (CSV t,m1,m2,theta) made with "
                              "visservo teach")
    rate: float = spec(1.0, lo=0.0, lo_open=True, hi=100.0,
                       help="time scale of the reference: 2 runs it twice as fast")
    speed: float = spec(0.3, lo=-1e3, hi=1e3, help="constant/circle: nu_d, m/s")
    omega: float = spec(4.0, lo=-1e3, hi=1e3, help="constant: omega_d, rad/s")
    xd1: float = spec(1.0, lo=-1e3, hi=1e3, help="constant: xd1(0), chained coordinates")
    xd2: float = spec(0.0, lo=-1e3, hi=1e3, help="constant: xd2(0)")
    xd3: float = spec(0.0, lo=-1e3, hi=1e3, help="constant: xd3(0) = thetad(0) - theta0")
    radius: float = spec(0.8, lo=0.0, lo_open=True, hi=1e3, help="circle: radius, m")
    cx: float = spec(0.0, lo=-1e3, hi=1e3, help="circle/figure8: centre X, m")
    cy: float = spec(0.0, lo=-1e3, hi=1e3, help="circle/figure8: centre Y, m")
    ax: float = spec(1.5, lo=0.0, lo_open=True, hi=1e3, help="figure8: half-width along X, m")
    ay: float = spec(0.75, lo=0.0, lo_open=True, hi=1e3, help="figure8: half-height along Y, m")
    period: float = spec(20.0, lo=0.0, lo_open=True, hi=1e5, help="figure8: period, s")
    on_image_origin: bool = spec(False, help="circle/figure8: centre the path on the floor "
                                             "point seen at the image origin (breaks "
                                             "Assumption 2 for a circle)")


@dataclass(frozen=True)
class RobotConfig:
    """Where the robot starts: a world pose (physical mode) or an error e(0) (error mode)."""

    x: float = spec(-1.0, lo=-1e3, hi=1e3, help="physical: initial X, m")
    y: float = spec(1.0, lo=-1e3, hi=1e3, help="physical: initial Y, m")
    theta: float = spec(0.0, lo=-1e3, hi=1e3, help="physical: initial heading, rad")
    e1: float = spec(-0.3, lo=-1e3, hi=1e3, help="error: e1(0)")
    e2: float = spec(1.4, lo=-1e3, hi=1e3, help="error: e2(0)")
    e3: float = spec(0.4, lo=-1e3, hi=1e3, help="error: e3(0)")


@dataclass(frozen=True)
class SimConfig:
    """How the run is integrated and recorded."""

    mode: str = spec("physical", choices=("error", "physical"),
                     help="error: the paper's error system (13)+(14)+(15); "
                          "physical: world robot -> camera -> controller")
    duration: float = spec(60.0, lo=0.0, lo_open=True, hi=1e6, help="simulated time, s")
    dt: float = spec(1e-3, lo=1e-6, hi=0.1, help="RK4 step, s")
    control_rate: float = spec(0.0, lo=0.0, hi=1e5,
                               help="0: continuous control; N: sample-and-hold at N Hz")
    record_dt: float = spec(0.01, lo=1e-6, hi=10.0, help="interval between recorded rows, s")


@dataclass(frozen=True)
class VisionConfig:
    """How the robot is measured: the simulation's truth, or found in the rendered image."""

    measurement: str = spec("truth", choices=("truth", "vision"),
                            help="truth: image coordinates from the model; vision: the robot's "
                                 "marker found in the rendered frame (needs sim.control_rate, "
                                 "the camera's frame rate)")
    latency_frames: int = spec(0, lo=0, hi=30, integer=True,
                               help="vision: frames between exposure and use")
    pixel_noise: float = spec(0.0, lo=0.0, hi=50.0, help="vision: centroid noise sigma, pixels")
    quantize: bool = spec(False, help="vision: round the centroid to whole pixels")
    theta_noise: float = spec(0.0, lo=0.0, hi=1.0, help="angle sensor noise sigma, rad")
    seed: int = spec(0, lo=0, hi=2**31 - 1, integer=True, help="vision: noise seed")
    lost_hold: float = spec(0.5, lo=0.0, hi=10.0,
                            help="vision: seconds the last command is held when the robot "
                                 "is out of view; then it stops until seen again")


SECTIONS: dict[str, type] = {
    "camera": CameraConfig,
    "controller": ControllerConfig,
    "reference": ReferenceConfig,
    "robot": RobotConfig,
    "sim": SimConfig,
    "vision": VisionConfig,
}


@dataclass(frozen=True)
class Config:
    """A complete, validated run configuration."""

    camera: CameraConfig = CameraConfig()
    controller: ControllerConfig = ControllerConfig()
    reference: ReferenceConfig = ReferenceConfig()
    robot: RobotConfig = RobotConfig()
    sim: SimConfig = SimConfig()
    vision: VisionConfig = VisionConfig()

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}

    def replace(self, **changes: dict[str, Any]) -> Config:
        """A copy with some values changed, e.g. replace(camera={"d": 0.5}); validated."""
        data = self.to_dict()
        for section, values in changes.items():
            data.setdefault(section, {}).update(values)
        return from_dict(data)


def _check_value(section: str, f: dataclasses.Field, value: Any) -> Any:
    key = f"{section}.{f.name}"
    m = f.metadata
    if m["boolean"]:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r}: must be true or false")
        return value
    if m["choices"] is None and isinstance(f.default, str):
        if not isinstance(value, str) or len(value) > 4096 or "\x00" in value:
            raise ConfigError(f"{key} = {value!r}: must be a text (a file path)")
        return value
    if m["choices"] is not None:
        if not isinstance(value, str) or value not in m["choices"]:
            raise ConfigError(f"{key} = {value!r}: must be one of {', '.join(m['choices'])}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if m["integer"] else "a number"
        raise ConfigError(f"{key} = {value!r}: must be {kind}")
    if not math.isfinite(value):
        raise ConfigError(f"{key} = {value}: must be a finite number")
    if m["integer"]:
        if value != int(value):
            raise ConfigError(f"{key} = {value}: must be an integer")
        value = int(value)
    else:
        value = float(value)
    lo, hi = m["lo"], m["hi"]
    if lo is not None and (value <= lo if m["lo_open"] else value < lo):
        bound = f"> {lo:g}" if m["lo_open"] else f">= {lo:g}"
        raise ConfigError(f"{key} = {value:g}: must be {bound}" +
                          (f" and <= {hi:g}" if hi is not None else ""))
    if hi is not None and value > hi:
        raise ConfigError(f"{key} = {value:g}: must be <= {hi:g}")
    return value


def _build_section(section: str, values: Any) -> Any:
    cls = SECTIONS[section]
    if not isinstance(values, dict):
        raise ConfigError(f"[{section}] must be a table of key = value")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in values:
        if key not in fields:
            raise ConfigError(f"unknown key {section}.{key}; allowed: {', '.join(fields)}")
    checked = {k: _check_value(section, fields[k], v) for k, v in values.items()}
    return cls(**checked)


def _check_consistency(cfg: Config) -> None:
    if cfg.sim.mode == "error" and cfg.camera.alpha_ratio != 1.0:
        raise ConfigError("camera.alpha_ratio must be 1 in error mode "
                          "(the error system (14) assumes alpha1 = alpha2 = d)")
    if cfg.sim.mode == "error" and cfg.controller.theta0_hat_error != 0.0:
        raise ConfigError("controller.theta0_hat_error needs sim.mode = 'physical' (the error "
                          "system (14) is written with the true theta0)")
    if cfg.sim.record_dt < cfg.sim.dt:
        raise ConfigError(f"sim.record_dt = {cfg.sim.record_dt:g}: must be >= sim.dt "
                          f"({cfg.sim.dt:g})")
    if cfg.reference.kind == "recorded":
        if not cfg.reference.file:
            raise ConfigError("reference.kind = 'recorded' needs reference.file (a recording)")
        from visservo.references import reference_from_config

        reference_from_config(cfg.reference, cfg.camera)  # a bad file fails here (cached)
    if cfg.vision.measurement == "vision" and (cfg.sim.mode != "physical"
                                               or cfg.sim.control_rate <= 0):
        raise ConfigError("vision.measurement = 'vision' needs sim.mode = 'physical' and "
                          "sim.control_rate > 0 (the camera's frame rate)")
    if cfg.sim.control_rate > 0 and 1.0 / cfg.sim.control_rate < cfg.sim.dt:
        raise ConfigError(f"sim.control_rate = {cfg.sim.control_rate:g}: its period must "
                          f"be >= sim.dt ({cfg.sim.dt:g} s)")


def from_dict(data: dict[str, Any]) -> Config:
    """A validated Config from nested dicts (missing keys take their defaults)."""
    if not isinstance(data, dict):
        raise ConfigError("a config must be a table of sections")
    for section in data:
        if section not in SECTIONS:
            raise ConfigError(f"unknown section [{section}]; allowed: {', '.join(SECTIONS)}")
    cfg = Config(**{s: _build_section(s, v) for s, v in data.items()})
    _check_consistency(cfg)
    return cfg


def _read_toml(text: str, origin: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{origin}: malformed TOML: {exc}") from None


def preset_names() -> list[str]:
    files = resources.files(PRESET_PACKAGE).iterdir()
    return sorted(p.name[:-5] for p in files if p.name.endswith(".toml"))


def preset_data(name: str) -> dict[str, Any]:
    if name not in preset_names():
        raise ConfigError(f"unknown preset {name!r}; allowed: {', '.join(preset_names())}")
    text = resources.files(PRESET_PACKAGE).joinpath(f"{name}.toml").read_text()
    return _read_toml(text, f"preset {name}")


def preset_description(name: str) -> str:
    return str(preset_data(name).pop("description", ""))


def read_text_file(path: str | Path, what: str) -> str:
    """A UTF-8 file's text; a one-line ConfigError naming what (e.g. "config file")."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{what} {str(p)!r} cannot be read: {exc}") from None


def file_data(path: str | Path) -> dict[str, Any]:
    return _read_toml(read_text_file(path, "config file"), f"config file {Path(path)}")


def merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """Section-wise update of base by extra (neither is modified)."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    for section, values in extra.items():
        if isinstance(values, dict) and isinstance(out.get(section), dict):
            out[section].update(values)
        else:
            out[section] = values
    return out


def parse_override(text: str) -> dict[str, dict[str, Any]]:
    """'section.key=value' as a nested dict; value parsed as a TOML value or a bare word."""
    name, sep, raw = text.partition("=")
    section, dot, key = name.strip().partition(".")
    if not sep or not dot or not section or not key:
        raise ConfigError(f"--set {text!r}: expected section.key=value")
    raw = raw.strip()
    if not raw:
        raise ConfigError(f"--set {text!r}: the value is empty")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word such as sat or figure8
    return {section: {key: value}}


def load(preset: str | None = None, config_file: str | Path | None = None,
         overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Preset, then config file, then --set overrides, validated as a whole."""
    data: dict[str, Any] = preset_data(preset) if preset else {}
    data.pop("description", None)
    if config_file is not None:
        extra = file_data(config_file)
        extra.pop("description", None)
        data = merge(data, extra)
    for text in overrides:
        data = merge(data, parse_override(text))
    return from_dict(data)


def to_toml(cfg: Config) -> str:
    """The config as TOML text that load(config_file=...) accepts again."""
    lines = []
    for section, values in cfg.to_dict().items():
        lines.append(f"[{section}]")
        for key, value in values.items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def describe_keys() -> str:
    """Every key with its default and help, for --help."""
    lines = []
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            lines.append(f"  {section}.{f.name} (default {f.default!r}): {f.metadata['help']}")
    return "\n".join(lines)
