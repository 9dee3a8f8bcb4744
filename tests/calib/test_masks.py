"""``omnivo calibrate --masks``: rig-body masks from what stays the same while the rig moves."""

import pytest

from omnivo.calib.masks import MaskConfig, propose_masks
from omnivo.cli.main import main
from omnivo.io.sequence import MASK_FILES, open_sequence
from omnivo.synth.render import RenderConfig
from omnivo.synth.sequence import SequenceConfig, generate_sequence
from omnivo.synth.trajectory import TrajectoryConfig

pytestmark = pytest.mark.slow  # renders a sequence


@pytest.fixture(scope="module")
def body_sequence(tmp_path_factory):
    """A rendered 10 s walk (20 frames at 2 fps: the scene moves through the image, the body does not)
    whose cameras see each other as 25° caps; the true masks are taken away."""
    root = tmp_path_factory.mktemp("body") / "seq"
    cfg = SequenceConfig(frames=20, layout="indoor", seed=41, extras=False, depth=False, body_cap_deg=25.0,
                         render=RenderConfig(width=256, height=128), trajectory=TrajectoryConfig(fps=2.0))
    generate_sequence(root, cfg)
    truth = open_sequence(root).masks
    for name in MASK_FILES.values():
        (root / name).unlink()
    return root, truth


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_proposed_masks_cover_the_body(body_sequence):
    root, truth = body_sequence
    masks = propose_masks(open_sequence(root), MaskConfig(frames=20))
    for camera in ("top", "bottom"):
        assert iou(~masks[camera], ~truth[camera]) > 0.8, camera  # measured: 0.94 top, 0.87 bottom
    # the scene around the horizon is never taken for the body
    assert masks["top"][40:88].all() and masks["bottom"][40:88].all()


def test_calibrate_masks_write(body_sequence, tmp_path, capsys):
    root, truth = body_sequence
    assert main(["calibrate", str(root), "--masks", "--frames", "20"]) == 0
    out = capsys.readouterr().out
    assert "of the image is the rig's body" in out and not (root / MASK_FILES["top"]).exists()
