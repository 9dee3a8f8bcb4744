import json

import pytest

from omnivo.cli.main import main
from omnivo.io.sequence import open_sequence


@pytest.mark.parametrize("argv, message", [
    (["pairs", "{out}", "--count", "0"], "--count"),
    (["pairs", "{out}", "--count", "1", "--size", "100x30"], "--size"),
    (["pairs", "{out}", "--count", "1", "--size", "big"], "--size"),
    (["pairs", "{out}", "--count", "1", "--workers", "0"], "--workers"),
    (["sequence", "{out}", "--frames", "2", "--speed", "3"], "--speed"),
    (["sequence", "{out}", "--frames", "2", "--fps", "0"], "--fps"),
    (["sequence", "{file}", "--frames", "2"], "not a folder"),
    (["pairs", "{file}", "--count", "1"], "not a folder"),
])
def test_bad_arguments_one_line_error(tmp_path, capsys, argv, message):
    (tmp_path / "file").write_text("x")
    argv = [a.replace("{out}", str(tmp_path / "out")).replace("{file}", str(tmp_path / "file")) for a in argv]
    assert main(["synth", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("omnivo: error:") and message in err and "\n" not in err


def test_pairs_sequence_and_bench(tmp_path, capsys):
    assert main(["synth", "pairs", str(tmp_path / "p"), "--count", "2", "--size", "32x16", "--seed", "1"]) == 0
    assert "2 pairs" in capsys.readouterr().out
    assert main(["synth", "pairs", str(tmp_path / "p"), "--count", "2", "--size", "32x16"]) == 2  # not empty
    assert main(["synth", "sequence", str(tmp_path / "s"), "--frames", "3", "--size", "32x16",
                 "--jpeg-quality", "90", "--no-depth"]) == 0
    assert len(open_sequence(tmp_path / "s")) == 3
    out = tmp_path / "bench.json"
    assert main(["synth", "bench", "--count", "2", "--workers", "1", "--size", "32x16", "--output", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["pairs"] == 2 and result["pairs_per_second"] > 0 and result["cpu_seconds_per_pair"] > 0
