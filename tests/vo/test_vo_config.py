import pytest

from omnivo.errors import ConfigError
from omnivo.vo.config import OdometryConfig, from_dict, load_config


class TestLoadConfig:
    def test_defaults_without_file(self):
        cfg = load_config(None)
        assert cfg == OdometryConfig()
        assert cfg.stereo == "sgbm" and cfg.lifting.filter is True

    def test_nested_yaml_and_overrides(self, tmp_path):
        p = tmp_path / "vo.yaml"
        p.write_text("matching:\n  face_size: 96\nlifting:\n  filter: false\nmap:\n  voxel_size: 0.03\n")
        cfg = load_config(p, overrides={"stereo": "gt", "map": {"enabled": False}})
        assert cfg.matching.face_size == 96 and cfg.lifting.filter is False
        assert cfg.map.voxel_size == 0.03 and cfg.map.enabled is False and cfg.stereo == "gt"
        assert cfg.matching.face_fov_deg == OdometryConfig().matching.face_fov_deg

    def test_settings_go_over_the_file_and_the_overrides(self, tmp_path):
        p = tmp_path / "vo.yaml"
        p.write_text("loops:\n  enabled: false\n  capacity: 7\nstereo: gt\n")
        cfg = load_config(p, overrides={"stereo": "sgbm"}, settings=["loops.enabled=true", "stereo=cubemap",
                                                                     "stereo_options.p1=4"])
        assert cfg.loops.enabled is True and cfg.loops.capacity == 7
        assert cfg.stereo == "cubemap" and cfg.stereo_options == {"p1": 4}

    @pytest.mark.parametrize("item, match", [("loops.enabld=true", r"--set\.loops: unknown key 'enabld'"),
                                             ("loops.enabled=3", r"--set\.loops\.enabled: expected true/false"),
                                             ("loops=1", r"--set\.loops: expected a mapping")])
    def test_a_bad_setting_is_an_error_naming_set(self, tmp_path, item, match):
        p = tmp_path / "vo.yaml"
        p.write_text("lifting:\n  filter: false\n")
        with pytest.raises(ConfigError, match=match):
            load_config(p, settings=[item])

    @pytest.mark.parametrize("text, key", [
        ("stero: gt\n", "stero"),
        ("lifting:\n  filtr: false\n", "filtr"),
        ("map:\n  voxel: 0.1\n", "voxel"),
    ])
    def test_unknown_key_is_an_error_naming_it(self, tmp_path, text, key):
        p = tmp_path / "bad.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=f"unknown key '{key}'"):
            load_config(p)

    @pytest.mark.parametrize("text", ["lifting:\n  filter: 3\n", "matching:\n  face_size: 1.5\n",
                                      "map: 4\n", "alignment:\n  robust_loss: 2\n"])
    def test_wrong_types(self, tmp_path, text):
        p = tmp_path / "bad.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=str(p)):
            load_config(p)

    @pytest.mark.parametrize("text, key", [
        ("alignment:\n  robust_loss: tukey\n", "alignment.robust_loss"),
        ("alignment:\n  covariance: exact\n", "alignment.covariance"),
        ("alignment:\n  weighting: equal\n", "alignment.weighting"),
        ("pose_graph:\n  robust_kernel: l1\n", "pose_graph.robust_kernel"),
    ])
    def test_unknown_choice_is_an_error_naming_the_key_and_the_choices(self, tmp_path, text, key):
        p = tmp_path / "bad.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=rf"{key}: expected one of \["):
            load_config(p)

    def test_unreadable_and_invalid_files(self, tmp_path):
        with pytest.raises(ConfigError, match="cannot read"):
            load_config(tmp_path / "missing.yaml")
        p = tmp_path / "broken.yaml"
        p.write_text("a: [1, 2\n")
        with pytest.raises(ConfigError, match="invalid YAML"):
            load_config(p)
        p.write_text("- 1\n- 2\n")
        with pytest.raises(ConfigError, match="mapping"):
            load_config(p)

    def test_round_trip_through_dict(self):
        cfg = OdometryConfig()
        cfg.keyframes.extra_edges = 5
        assert from_dict(OdometryConfig, cfg.to_dict()) == cfg


class TestPipelineConfig:
    def test_automatic_by_default_two_stereo_workers_from_1024_px_wide(self):
        pipeline = load_config().pipeline
        assert pipeline.stereo_workers == 0
        assert [pipeline.workers(w) for w in (256, 512, 1023, 1024, 2048)] == [1, 1, 1, 2, 2]

    def test_set_from_yaml_wins_at_every_width(self, tmp_path):
        p = tmp_path / "vo.yaml"
        p.write_text("pipeline:\n  stereo_workers: 3\n")
        pipeline = load_config(p).pipeline
        assert pipeline.stereo_workers == 3 and pipeline.workers(512) == pipeline.workers(2048) == 3

    @pytest.mark.parametrize("text, match", [
        ("pipeline:\n  stereo_workers: -1\n", "pipeline.stereo_workers: must be ≥ 0"),
        ("pipeline:\n  stereo_workers: 1.5\n", "stereo_workers"),
        ("pipeline:\n  workers: 2\n", "unknown key 'workers'"),
    ])
    def test_invalid_values_and_unknown_keys_are_errors(self, tmp_path, text, match):
        p = tmp_path / "bad.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_config(p)
