import math

import pytest

from visservo import config
from visservo.config import ConfigError


def test_presets_load_and_carry_the_keys_users_rely_on():
    assert {"paper", "figure8", "circle"} <= set(config.preset_names())
    for name in config.preset_names():
        d = config.load(name).to_dict()
        for key in ("camera.d", "camera.theta0", "camera.px", "camera.py", "camera.oc1",
                    "camera.oc2", "controller.k1", "controller.k2", "controller.Vd",
                    "controller.p0"):
            section, k = key.split(".")
            assert k in d[section]


def test_paper_preset_values():
    c = config.load("paper")
    assert (c.camera.d, c.controller.k1, c.controller.k2, c.controller.Vd, c.controller.p0) == (
        0.2, 54.0, 11.0, 1.0, 7.0)
    assert (c.reference.speed, c.reference.omega) == (0.3, 4.0)
    assert (c.robot.e1, c.robot.e2, c.robot.e3) == (-0.3, 1.4, 0.4)
    assert c.controller.switch == "sgn" and c.sim.mode == "error"


@pytest.mark.parametrize("override, key", [
    ("camera.d=-1", "camera.d"),
    ("camera.d=0", "camera.d"),
    ("camera.d=nan", "camera.d"),
    ("camera.d=inf", "camera.d"),
    ("controller.k1=abc", "controller.k1"),
    ("controller.switch=foo", "controller.switch"),
    ("sim.duration=-5", "sim.duration"),
    ("camera.width=10.5", "camera.width"),
    ("camera.zoom=2", "camera.zoom"),
    ("lens.d=2", "lens"),
    ("controller.k1=true", "controller.k1"),
])
def test_bad_values_name_the_key(override, key):
    with pytest.raises(ConfigError) as exc:
        config.load("figure8", overrides=[override])
    msg = str(exc.value)
    assert key in msg and "\n" not in msg


def test_bad_override_syntax_and_preset():
    for bad in ("camera.d", "d=3", "camera.d="):
        with pytest.raises(ConfigError, match="--set"):
            config.parse_override(bad)
    with pytest.raises(ConfigError, match="unknown preset 'nope'; allowed: circle"):
        config.load("nope")


def test_config_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        config.load(config_file=tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera\nd = 1")
    with pytest.raises(ConfigError, match="malformed TOML"):
        config.load(config_file=bad)
    flat = tmp_path / "flat.toml"
    flat.write_text("camera = 3")
    with pytest.raises(ConfigError, match=r"\[camera\]"):
        config.load(config_file=flat)


def test_toml_round_trip(tmp_path):
    cfg = config.load("figure8", overrides=["camera.d=0.25", "controller.switch=sgn"])
    path = tmp_path / "c.toml"
    path.write_text(config.to_toml(cfg))
    assert config.load(config_file=path) == cfg


def test_override_order_and_replace():
    cfg = config.load("paper", overrides=["camera.d=0.3", "camera.d=0.4"])
    assert cfg.camera.d == 0.4
    assert cfg.replace(controller={"k1": 2.0}).controller.k1 == 2.0
    with pytest.raises(ConfigError, match="controller.k1"):
        cfg.replace(controller={"k1": math.nan})


def test_error_mode_needs_equal_scale_factors():
    with pytest.raises(ConfigError, match="alpha_ratio"):
        config.load("paper", overrides=["camera.alpha_ratio=1.5"])
