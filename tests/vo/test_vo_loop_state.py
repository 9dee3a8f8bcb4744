"""vo.loop_state: the loop database's keyframes and the loop results saved for ``--resume`` and read
back exactly; the saved keyframes stay bounded like the database."""

import dataclasses
import json

import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.mapping.keyframe_store import KeyframeStore
from omnivo.vo.config import LoopConfig, OdometryConfig
from omnivo.vo.loop_state import (LOOP_KEYFRAMES_DIR, LOOP_LOG, LoopState, LoopStateSaver, keyframe_arrays,
                                  keyframe_of, pending_keyframes, restore_loops, result_of, result_record)
from omnivo.vo.loops import LoopClosure, LoopKeyframe, LoopResult

from test_vo_loops import RIG, keyframe


@pytest.fixture(scope="module")
def kf():
    return keyframe(7, [0.0, 0.3, 0.0])[0]


def assert_same_keyframe(a: LoopKeyframe, b: LoopKeyframe):
    assert a.index == b.index
    for part in ("descriptor", "view", "lifted", "photo"):
        x, y = getattr(a, part), getattr(b, part)
        for f in dataclasses.fields(x):
            u, v = getattr(x, f.name), getattr(y, f.name)
            if isinstance(u, np.ndarray):
                assert u.dtype == v.dtype and u.shape == v.shape, (part, f.name)
                np.testing.assert_array_equal(u, v)
            else:
                assert u == v, (part, f.name)


class TestKeyframeArrays:
    def test_round_trip_through_a_spilled_store(self, kf, tmp_path):
        assert kf.photo is not None and kf.view.flow_faces is not kf.view.faces
        store = KeyframeStore(tmp_path / "s")
        store[kf.index] = keyframe_arrays(kf)
        back = keyframe_of(KeyframeStore(tmp_path / "s")[kf.index])
        assert_same_keyframe(kf, back)
        assert back.nbytes() == kf.nbytes()

    def test_without_photometric_part_and_with_shared_flow_faces(self, kf):
        plain = dataclasses.replace(kf, photo=None, view=dataclasses.replace(kf.view, flow_faces=kf.view.faces))
        back = keyframe_of(keyframe_arrays(plain))
        assert back.photo is None and back.view.flow_faces is back.view.faces
        assert_same_keyframe(dataclasses.replace(plain, photo=kf.photo), dataclasses.replace(back, photo=kf.photo))


class TestResultRecord:
    def test_round_trip_at_full_precision(self):
        rng = np.random.default_rng(0)
        r = LoopResult(query=np.int64(40), match=12, similarity=np.float32(0.93), yaw_deg=-37.123456789,
                       accepted=True, inliers=np.int64(91), matches=150, T_match_query=rng.normal(size=(4, 4)),
                       covariance=rng.normal(size=(6, 6)), chi2=3.2, correction_m=0.0123, correction_deg=0.45)
        kind, back = result_of(json.loads(json.dumps(result_record("accepted", r))))
        assert kind == "accepted" and back.query == 40 and back.inliers == 91 and back.accepted
        assert back.similarity == float(np.float32(0.93)) and back.yaw_deg == r.yaw_deg
        np.testing.assert_array_equal(back.T_match_query, r.T_match_query)
        np.testing.assert_array_equal(back.covariance, r.covariance)
        unverified = result_of(json.loads(json.dumps(result_record("rejected", LoopResult(1, 0, 0.9, 0.0)))))[1]
        assert np.isnan(unverified.chi2) and np.all(np.isnan(unverified.covariance))


def closure(capacity=3):
    cfg = OdometryConfig(stereo="gt", loops=LoopConfig(enabled=True, capacity=capacity))
    return LoopClosure(cfg, RIG, threaded=False)


class TestSaver:
    def test_files_follow_the_bounded_database_and_the_log_grows_by_the_new_results(self, kf, tmp_path):
        loops = closure(capacity=3)
        saver = LoopStateSaver(tmp_path)
        for i in range(2):
            loops.db.add(dataclasses.replace(kf, index=i))
        loops.rejected.append(LoopResult(1, 0, 0.9, 5.0, reason="12 inliers of 40 matches"))
        first = saver.save(loops)
        for i in range(2, 6):
            loops.db.add(dataclasses.replace(kf, index=i))
        loops.accepted.append(LoopResult(5, 2, 0.95, 1.0, accepted=True, chi2=1.5))
        second = saver.save(loops)
        files = tmp_path / LOOP_KEYFRAMES_DIR
        assert sorted(int(p.stem) for p in files.iterdir()) == [0, 1, 3, 4, 5]  # 2 came and went between saves
        saver.prune(loops)
        assert sorted(int(p.stem) for p in files.iterdir()) == [3, 4, 5]
        lines = (tmp_path / LOOP_LOG).read_text().splitlines()
        assert [json.loads(x)["kind"] for x in lines] == ["rejected", "accepted"]
        assert 0 < first.log_size < second.log_size == (tmp_path / LOOP_LOG).stat().st_size

    def test_restore_takes_back_the_state_saved_at_a_frame(self, kf, tmp_path):
        loops = closure(capacity=10)
        saver = LoopStateSaver(tmp_path)
        for i in (0, 10, 20):
            loops.db.add(dataclasses.replace(kf, index=i))
        loops.accepted.append(LoopResult(20, 0, 0.95, 1.0, accepted=True, chi2=1.5))
        loops.relocaliser.set_rng_state(np.random.default_rng(99).bit_generator.state)
        loops.verify_s = 1.25
        state = saver.save(loops)
        loops.db.add(dataclasses.replace(kf, index=30))      # after the saved state: dropped again
        loops.rejected.append(LoopResult(30, 0, 0.9, 0.0, reason="later"))
        saver.save(loops)

        again = closure(capacity=10)
        restore_loops(again, tmp_path, state, frame=20)
        assert [k.index for k in again.db.keyframes] == [0, 10, 20]
        small = closure(capacity=2)   # more files than the database holds (killed before a prune)
        restore_loops(small, tmp_path, state, frame=20)
        assert [k.index for k in small.db.keyframes] == [10, 20]
        assert [(r.query, r.match) for r in again.accepted] == [(20, 0)] and again.rejected == []
        assert again.relocaliser.rng_state() == loops.relocaliser.rng_state() and again.verify_s == 1.25
        assert again.verifier.rng_state() == again.gated_rng_state == state.verifier_rng
        assert (tmp_path / LOOP_LOG).stat().st_size == state.log_size
        assert [k.index for k in pending_keyframes(again, [0, 10, 17, 20], frame=20)] == [20]  # due at 25

    def test_a_short_log_is_an_input_error(self, tmp_path):
        (tmp_path / LOOP_LOG).write_text("")
        with pytest.raises(InputError, match="shorter"):
            restore_loops(closure(), tmp_path, LoopState(log_size=100), frame=0)
