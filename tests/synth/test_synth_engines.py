"""``omnivo synth pairs|sequence --engine ray``: Ray tasks reproduce the local render file for file."""

import pytest

from omnivo.cli.main import main
from omnivo.scale.engines import RayEngine
from omnivo.synth.pairs import PairsConfig, generate_pairs
from omnivo.synth.sequence import SequenceConfig, generate_sequence

from synth_helpers import small

PAIRS = PairsConfig(count=5, layout="mixed", seed=11, pairs_per_scene=2, render=small(32))
"""Three scenes (three tasks), the last one with a single pair."""
SEQUENCE = SequenceConfig(frames=6, layout="indoor", seed=3, render=small(48))
"""Two tasks of FRAMES_PER_TASK frames."""

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("ray_local")]


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_pairs_on_ray_match_a_local_render(tmp_path):
    generate_pairs(tmp_path / "local", PAIRS)
    with RayEngine(cpus_per_task=1) as engine:
        res = generate_pairs(tmp_path / "ray", PAIRS, engine=engine)
    assert res.count == 5 and len(_files(tmp_path / "ray")) > 5 * 7
    assert _files(tmp_path / "ray") == _files(tmp_path / "local")


def test_sequence_on_ray_matches_a_local_render(tmp_path):
    generate_sequence(tmp_path / "local", SEQUENCE, command="test")
    with RayEngine(cpus_per_task=1) as engine:
        generate_sequence(tmp_path / "ray", SEQUENCE, command="test", engine=engine)
    assert _files(tmp_path / "ray") == _files(tmp_path / "local")


def test_cli_engine_option(tmp_path):
    args = ["synth", "pairs", "--count", "2", "--size", "32x16", "--seed", "4"]
    assert main([*args[:2], str(tmp_path / "local"), *args[2:]]) == 0
    assert main([*args[:2], str(tmp_path / "ray"), *args[2:], "--engine", "ray", "--workers", "2"]) == 0
    assert _files(tmp_path / "ray") == _files(tmp_path / "local")
