import cv2
import numpy as np
import pytest

from omnivo.errors import ConfigError
from omnivo.vo.config import FlowConfig
from omnivo.vo.flow import DISFlow, flow_backends, make_flow, register_flow


def textured(rng, n=96):
    img = rng.uniform(0, 255, (n, n)).astype(np.float32)
    return cv2.GaussianBlur(img, (0, 0), 2.0)


def shift(img, dx, dy):
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, img.shape[::-1], flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


class TestDISFlow:
    @pytest.mark.parametrize("preset", ["ultrafast", "fast", "medium"])
    def test_recovers_a_subpixel_shift(self, preset):
        rng = np.random.default_rng(0)
        a = textured(rng)
        b = shift(a, 2.4, -1.3)
        to8 = lambda x: np.clip(x * 4 - 384, 0, 255).astype(np.uint8)  # stretch the blurred contrast
        f = DISFlow(preset)(to8(a)[None], to8(b)[None])
        assert f.shape == (1, 96, 96, 2) and f.dtype == np.float32
        inner = f[0, 16:-16, 16:-16]
        np.testing.assert_allclose(np.median(inner.reshape(-1, 2), axis=0), [2.4, -1.3], atol=0.15)

    def test_coarser_flow_on_halved_images_keeps_the_resolution(self):
        rng = np.random.default_rng(1)
        a = textured(rng, 192)
        b = shift(a, 4.8, -2.6)
        to8 = lambda x: np.clip(x * 4 - 384, 0, 255).astype(np.uint8)
        half = lambda x: cv2.resize(to8(x), (96, 96), interpolation=cv2.INTER_AREA)[None]
        dis = DISFlow("ultrafast")
        coarse = dis.coarser(1)
        assert (dis.coarser_levels, coarse.coarser_levels) == (2, 1)
        f = coarse(half(a), half(b))
        assert f.shape == (1, 96, 96, 2)
        np.testing.assert_allclose(np.median(f[0, 16:-16, 16:-16].reshape(-1, 2), axis=0), [2.4, -1.3], atol=0.15)
        with pytest.raises(ValueError, match="levels"):
            coarse.coarser(2)

    def test_rejects_bad_input(self):
        with pytest.raises(ValueError):
            DISFlow()(np.zeros((2, 8, 8), np.uint8), np.zeros((2, 8, 9), np.uint8))
        with pytest.raises(ConfigError, match="preset"):
            DISFlow("slow")


class TestRegistry:
    def test_unknown_method(self):
        with pytest.raises(ConfigError, match="unknown flow backend 'raft'"):
            make_flow(FlowConfig(method="raft"))

    def test_a_learned_flow_plugs_in(self):
        class ZeroFlow:
            def __call__(self, a, b):
                return np.zeros(a.shape + (2,), np.float32)

        register_flow("zero-test", lambda cfg: ZeroFlow())
        assert "zero-test" in flow_backends()
        f = make_flow(FlowConfig(method="zero-test"))
        assert f(np.zeros((3, 4, 4), np.uint8), np.zeros((3, 4, 4), np.uint8)).shape == (3, 4, 4, 2)
