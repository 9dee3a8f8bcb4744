"""Command-line settings (:mod:`omnivo.config`): ``--set KEY=VALUE`` items → nested config overrides."""

import pytest

from omnivo.config import dotted_overrides, parse_settings, settings_overrides
from omnivo.errors import ConfigError, InputError


class TestParseSettings:
    def test_values_are_yaml(self):
        assert parse_settings(["a=true", "b=4", "c=0.5", "d=[1, 2]", "e=sgbm", "f=", " g = x"]) == {
            "a": True, "b": 4, "c": 0.5, "d": [1, 2], "e": "sgbm", "f": None, "g": "x"}

    def test_the_last_of_a_key_wins(self):
        assert parse_settings(["a=1", "a=2"]) == {"a": 2}

    @pytest.mark.parametrize("item", ["loops", "=3", " =3"])
    def test_an_item_without_a_key_and_a_value(self, item):
        with pytest.raises(InputError, match="expected KEY=VALUE"):
            parse_settings([item])

    def test_a_value_that_is_not_yaml(self):
        with pytest.raises(InputError, match=r"--set 'a=\[1': the value is not valid YAML"):
            parse_settings(["a=[1"])


class TestDottedOverrides:
    def test_dotted_keys_nest(self):
        assert dotted_overrides({"loops.enabled": True, "loops.capacity": 3, "stereo": "gt", "a.b.c": 1}) == {
            "loops": {"enabled": True, "capacity": 3}, "stereo": "gt", "a": {"b": {"c": 1}}}

    def test_a_key_that_is_a_value_and_a_section(self):
        with pytest.raises(ConfigError, match="'loops' is set as a value and as a section"):
            dotted_overrides({"loops": 1, "loops.enabled": True})


def test_settings_overrides_parse_then_nest():
    assert settings_overrides(["loops.enabled=true", "stereo_options.p1=4"]) == {
        "loops": {"enabled": True}, "stereo_options": {"p1": 4}}
    assert settings_overrides([]) == {}
