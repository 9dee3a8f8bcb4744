"""omnivo.vo.tracker_state: the saved tracker state's JSON, without dataclasses.asdict's deep copy."""

import json
from dataclasses import asdict

import numpy as np

from omnivo.vo.resume import SavedState
from omnivo.vo.tracker_state import TrackerState, fields_dict


def _state() -> TrackerState:
    rng = np.random.default_rng(3)
    rng.random(5)
    T, cov = np.eye(4), np.diag(np.arange(1.0, 7.0))
    return TrackerState(recent_keyframes=[0, 10, 20], prev=24, prev_index=25, T_world_prev=np.eye(4).ravel().tolist(),
                        velocity=rng.random(6).tolist(), since_tracked=1, velocity_known=True,
                        rng=rng.bit_generator.state, totals={"flow": 1.25, "align": 0.5}, lost_run=0,
                        since_keyframe=[TrackerState.pose_entry(k, T, cov) for k in range(21, 26)])


class TestFieldsDict:
    def test_the_same_json_as_asdict(self):
        state = _state()
        assert json.dumps(state.to_json()) == json.dumps(asdict(state))
        saved = SavedState(frame=25, frames_size=4096, graph_size=1234, tracker=state.to_json(),
                           stage_totals={"stereo": 2.0}, chain_size=77, loops={"log_size": 3, "verify_s": 0.5})
        assert json.dumps(fields_dict(saved)) == json.dumps(asdict(saved))

    def test_values_are_not_copied(self):
        state = _state()
        assert state.to_json()["since_keyframe"] is state.since_keyframe

    def test_round_trip(self):
        state = _state()
        back = TrackerState.from_json(json.loads(json.dumps(state.to_json())))
        assert back == state
