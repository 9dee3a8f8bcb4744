"""``omnivo run --resume OUT``: the argument checks (one line, exit code 2) before anything runs."""

import json

import pytest

from omnivo.cli.main import main


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    return err[0]


class TestResumeArguments:
    def test_nothing_saved(self, tmp_path, capsys):
        assert main(["run", "--resume", str(tmp_path), "--quiet"]) == 2
        line = one_error_line(capsys)
        assert "no saved run state" in line and str(tmp_path) in line

    def test_not_a_folder(self, tmp_path, capsys):
        assert main(["run", "--resume", str(tmp_path / "none"), "--quiet"]) == 2
        assert "not a folder" in one_error_line(capsys)

    @pytest.mark.parametrize("extra, named", [(["seq"], "sequence"), (["--stereo", "gt"], "--stereo"),
                                              (["--out", "x"], "--out"), (["--no-map"], "--no-map"),
                                              (["--max-frames", "3"], "--max-frames"),
                                              (["--set", "loops.enabled=true"], "--set")])
    def test_settings_come_from_the_run(self, tmp_path, capsys, extra, named):
        assert main(["run", "--resume", str(tmp_path), *extra, "--quiet"]) == 2
        line = one_error_line(capsys)
        assert "--resume" in line and line.endswith(f"drop {named}")

    @pytest.mark.parametrize("args", [["seq"], ["--out", "x"]])
    def test_sequence_and_out_needed_without_resume(self, capsys, args):
        assert main(["run", *args, "--quiet"]) == 2
        assert "SEQUENCE and --out" in one_error_line(capsys)

    def test_a_bad_setting_stops_before_the_sequence_is_read(self, tmp_path, capsys):
        assert main(["run", str(tmp_path / "none"), "--out", str(tmp_path / "o"), "--set", "lifting.filtre=false",
                     "--quiet"]) == 2
        line = one_error_line(capsys)
        assert "--set" in line and "unknown key 'filtre'" in line
        assert not (tmp_path / "o").exists()

    def test_damaged_state(self, tmp_path, capsys):
        (tmp_path / "resume").mkdir()
        (tmp_path / "resume" / "setup.json").write_text(json.dumps({"sequence": "s", "config": {}, "frames": 3}))
        (tmp_path / "resume" / "state.json").write_text("{not json")
        assert main(["run", "--resume", str(tmp_path), "--quiet"]) == 2
        assert "state.json" in one_error_line(capsys)
