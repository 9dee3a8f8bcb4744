"""``omnivo run`` on a rendered non-ideal rig: with calib.yaml's true extrinsics it tracks as well as
an ideal rig; without them it does not."""

import dataclasses

import pytest

from omnivo.io.calib import load_calib, save_calib
from omnivo.synth.render import RenderConfig
from omnivo.synth.sequence import SequenceConfig, generate_sequence
from omnivo.vo.run import run_sequence

pytestmark = pytest.mark.slow  # renders and tracks a sequence

FRAMES = 16
CFG = SequenceConfig(frames=FRAMES, layout="chaotic", seed=44, extras=False, render=RenderConfig(width=384, height=192),
                     top_rotation_deg=(-2.0, 1.5, 1.2), top_offset_m=(-0.015, 0.013))


@pytest.fixture(scope="module")
def rig_sequences(tmp_path_factory):
    root = tmp_path_factory.mktemp("real_rig")
    turned = generate_sequence(root / "turned", CFG).root
    ideal = generate_sequence(root / "ideal", dataclasses.replace(CFG, top_rotation_deg=(0.0, 0.0, 0.0),
                                                                  top_offset_m=(0.0, 0.0))).root
    blind = root / "no_extrinsics"
    generate_sequence(blind, CFG)
    save_calib(blind / "calib.yaml", dataclasses.replace(load_calib(blind), rig=None))
    return turned, ideal, blind


def rte(seq, out):
    summary = run_sequence(seq, out, build_map=False, progress=False)
    assert summary.lost == 0
    return summary.metrics["rte_m"]["rmse"], summary.metrics["rre_deg"]["rmse"]


def test_true_extrinsics_track_like_the_ideal_rig(rig_sequences, tmp_path):
    turned, ideal, blind = rig_sequences
    assert not load_calib(turned).is_ideal and load_calib(ideal).is_ideal
    (rte_rig, rre_rig), (rte_ideal, rre_ideal) = rte(turned, tmp_path / "t"), rte(ideal, tmp_path / "i")
    rte_blind, _ = rte(blind, tmp_path / "b")
    # measured at 384×192: RTE 0.0096 m (ideal rig 0.0104, without the extrinsics 0.047), RRE 0.068° (0.068°)
    assert rte_rig < 0.012 and rre_rig < 0.08
    assert rte_rig < 1.2 * rte_ideal and rre_rig < 1.2 * rre_ideal
    assert rte_blind > 3 * rte_rig
