"""Config loading: defaults, the documented default file, and errors that name file, line and key."""

import re
from pathlib import Path

import pytest
from pydantic import BaseModel

from pipeline.config import Config, ConfigError, load_config

ROOT = Path(__file__).resolve().parents[1]


def test_default_yaml_equals_builtin_defaults():
    # configs/default.yaml documents every key; it must say exactly what the code defaults are.
    assert load_config(ROOT / "configs" / "default.yaml") == Config()


def test_default_yaml_lists_every_key():
    import yaml

    text = (ROOT / "configs" / "default.yaml").read_text()
    data = yaml.safe_load(text)

    def keys(model, prefix=""):
        for name in type(model).model_fields:
            value = getattr(model, name)
            if isinstance(value, BaseModel):
                yield from keys(value, f"{prefix}{name}.")
            else:
                yield f"{prefix}{name}"

    def has(d, dotted):
        for part in dotted.split("."):
            if not isinstance(d, dict) or part not in d:
                return False
            d = d[part]
        return True

    missing = [k for k in keys(Config()) if not has(data, k)]
    assert missing == []


def test_misspelt_key_names_key_file_and_line(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("unroll:\n  rotation: euler\nmatch:\n  dp:\n    stencl: 7\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:5:")
    assert "match.dp.stencl" in msg
    assert "\n" not in msg


def test_wrong_type_and_range(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("blend:\n  tau: lots\n")
    with pytest.raises(ConfigError, match=r":2: blend.tau: .*'lots'"):
        load_config(p)
    p.write_text("blend:\n  tau: 1.5\n")
    with pytest.raises(ConfigError, match=r":2: blend.tau"):
        load_config(p)
    p.write_text("landmarks:\n  select: some\n")
    with pytest.raises(ConfigError, match=r"first:K"):
        load_config(p)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("match:\n  dp: [1, 2\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_config(p)
    p.write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(p)


def test_safe_loader_refuses_objects(tmp_path):
    p = tmp_path / "evil.yaml"
    p.write_text("blend: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ConfigError):
        load_config(p)


def test_overrides_merge_into_sections(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("match:\n  dp:\n    stencil: 7\n")
    cfg = load_config(p, overrides={"match": {"symmetric": True}})
    assert cfg.match.dp.stencil == 7 and cfg.match.symmetric is True
    assert cfg.match.refine.enabled is True


def test_key_given_twice_is_an_error_with_its_line(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("blend:\n  tau: 0.2\nmatch:\n  symmetric: true\nblend:\n  tau: 0.9\n")
    with pytest.raises(ConfigError, match=r":5: invalid YAML: key 'blend' is given twice"):
        load_config(p)


@pytest.mark.parametrize(("yaml_text", "hint"), [
    ("landmarks:\n  min_speed_leg_per_sec: 0\n", "did you mean 'landmarks.min_speed_leg_per_s'?"),
    ("match:\n  min_speed_leg_per_s: 0\n", "did you mean 'landmarks.min_speed_leg_per_s'?"),  # wrong section
    ("landmark:\n  select: matched\n", "did you mean 'landmarks'?"),
])
def test_an_unknown_key_gets_a_suggestion(tmp_path, yaml_text, hint):
    p = tmp_path / "c.yaml"
    p.write_text(yaml_text)
    with pytest.raises(ConfigError, match=re.escape(hint)):
        load_config(p)


def test_a_key_like_none_gets_no_suggestion(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("landmarks:\n  zzzz: 0\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert "unknown key 'landmarks.zzzz'" in str(err.value) and "did you mean" not in str(err.value)
