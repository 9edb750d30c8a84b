"""Property-based fuzzing of the config layer (issue 7): any TOML text and any --set string
either loads or raises ConfigError with a one-line message - never another exception."""

from __future__ import annotations

import dataclasses
import os
import tempfile

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from visservo import config
from visservo.config import Config, ConfigError

SECTIONS = list(config.SECTIONS)
KEYS = sorted({f.name for cls in config.SECTIONS.values() for f in dataclasses.fields(cls)})
FUZZ = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])

names = st.one_of(st.sampled_from(SECTIONS + KEYS + ["description"]),
                  st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,8}", fullmatch=True))
scalar_literals = st.one_of(
    st.sampled_from(["nan", "+nan", "-nan", "inf", "-inf", "1e400", "-1e400", "1e300",
                     "0", "-0.0", "1_000", "0x10", "0o7", "0b1", "99999999999999999999",
                     "true", "false", '""', '"sgn"', '"sat"', '"tanh"', '"paper"',
                     '"physical"', '"error"', '"vision"', '"truth"', '"figure8"',
                     "1979-05-27T07:32:00Z", "07:32:00", "1979-05-27", "[]", "{}",
                     "[1, 2]", '{a = 1}', "3.0", "-1", "1e-320", "5e-324"]),
    st.integers(-2**70, 2**70).map(str),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.text(max_size=12).map(lambda s: '"' + s.replace("\\", "\\\\").replace('"', '\\"')
                             .replace("\n", "\\n") + '"'))
values = st.recursive(scalar_literals, lambda inner: st.one_of(
    st.lists(inner, max_size=3).map(lambda xs: "[" + ", ".join(xs) + "]"),
    st.dictionaries(names, inner, max_size=3).map(
        lambda d: "{" + ", ".join(f"{k} = {v}" for k, v in d.items()) + "}")), max_leaves=6)
tables = st.dictionaries(names, st.dictionaries(names, values, max_size=5), max_size=6)


def _toml(data: dict[str, dict[str, str]], top: dict[str, str]) -> str:
    lines = [f"{k} = {v}" for k, v in top.items()]
    for section, items in data.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {v}" for k, v in items.items()]
    return "\n".join(lines) + "\n"


def _loads_or_one_line_error(**kwargs) -> None:
    try:
        cfg = config.load(**kwargs)
    except ConfigError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "\r" not in msg, repr(msg)
    else:
        assert isinstance(cfg, Config)


def _load_text(text: str, preset: str | None = "figure8") -> None:
    fd, path = tempfile.mkstemp(suffix=".toml")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", errors="surrogatepass") as f:
            f.write(text)
        _loads_or_one_line_error(preset=preset, config_file=path)
    finally:
        os.unlink(path)


@FUZZ
@given(tables, st.dictionaries(names, values, max_size=3), st.sampled_from([None, "figure8"]))
def test_structured_toml_loads_or_raises_one_line_config_error(data, top, preset):
    _load_text(_toml(data, top), preset)


@FUZZ
@given(st.text(max_size=200))
def test_any_text_as_a_config_file_loads_or_raises_one_line_config_error(text):
    _load_text(text)


@FUZZ
@given(st.binary(max_size=100))
def test_any_bytes_as_a_config_file_raise_only_config_error(data):
    fd, path = tempfile.mkstemp(suffix=".toml")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        _loads_or_one_line_error(preset="figure8", config_file=path)
    finally:
        os.unlink(path)


@FUZZ
@given(st.one_of(
    st.text(max_size=60),
    st.builds(lambda s, k, v: f"{s}.{k}={v}", names, names, values),
    st.builds(lambda s, k, v: f"{s}.{k}={v}", names, names, st.text(max_size=20))))
def test_any_set_string_loads_or_raises_one_line_config_error(text):
    _loads_or_one_line_error(preset="figure8", overrides=[text])
