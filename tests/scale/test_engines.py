"""omnivo.scale.engines: the local pool and Ray run the same tasks with the same outcomes.

Task functions are from the standard library: a Ray worker imports a task function by its module,
and test modules are not importable there.
"""

import math
import sys

import pytest

from omnivo.cli.main import main
from omnivo.errors import InputError
from omnivo.scale.engines import RAY_MISSING, LocalEngine, RayEngine, make_engine

TASKS = [4.0, 9.0, -1.0, 16.0]
"""math.sqrt(-1.0) raises ValueError: a failing task among good ones."""


def _check_outcomes(outcomes):
    assert sorted(o.index for o in outcomes) == [0, 1, 2, 3]
    by_index = {o.index: o for o in outcomes}
    assert [by_index[i].value for i in (0, 1, 3)] == [2.0, 3.0, 4.0]
    bad = by_index[2]
    assert not bad.ok and bad.error == "ValueError: math domain error" and isinstance(bad.exception, ValueError)
    assert all(by_index[i].task_s >= 0 and by_index[i].host for i in (0, 1, 3))


@pytest.mark.parametrize("workers", [1, 2])
def test_local_engine(workers):
    with LocalEngine(workers) as engine:
        _check_outcomes(list(engine.imap(math.sqrt, TASKS, desc="t", progress=False)))
        ordered = list(engine.imap(math.sqrt, TASKS, desc="t", ordered=True, progress=False))
        assert [o.index for o in ordered] == [0, 1, 2, 3]
        assert list(engine.map(math.sqrt, [1.0, 4.0], desc="t", progress=False)) == [1.0, 2.0]
        assert sorted(engine.map(math.sqrt, [1.0, 4.0], desc="t", ordered=False, progress=False)) == [1.0, 2.0]
        with pytest.raises(ValueError, match="math domain error"):
            list(engine.map(math.sqrt, TASKS, desc="t", progress=False))
        assert engine.parallel == (workers > 1)


@pytest.mark.slow  # starts the session's Ray (seconds)
def test_ray_engine(ray_local):
    with RayEngine(cpus_per_task=1) as engine:
        outcomes = list(engine.imap(math.sqrt, TASKS, desc="t", progress=False))
        _check_outcomes(outcomes)
        assert engine.slots == 2 and engine.describe()["cpus"] == 2
        assert list(engine.map(math.sqrt, [1.0, 4.0, 9.0], desc="t", progress=False)) == [1.0, 2.0, 3.0]
        with pytest.raises(ValueError, match="math domain error"):
            list(engine.map(math.sqrt, TASKS, desc="t", progress=False))
    assert ray_local.is_initialized()  # a Ray the engine did not start stays up


@pytest.mark.slow
def test_ray_task_larger_than_any_node(ray_local):
    with pytest.raises(InputError, match="reserves 3 CPUs"):
        RayEngine(cpus_per_task=3).start()


def test_ray_missing_is_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray → ImportError
    with pytest.raises(InputError) as info:
        make_engine("ray")
    assert str(info.value) == RAY_MISSING and "\n" not in RAY_MISSING
    assert main(["synth", "pairs", str(tmp_path / "p"), "--count", "1", "--engine", "ray"]) == 2
    assert capsys.readouterr().err == f"omnivo: error: {RAY_MISSING}\n"


def test_engine_settings():
    with pytest.raises(InputError, match="--address is for --engine ray"):
        make_engine("local", address="127.0.0.1:6379")
    with pytest.raises(InputError, match="--workers"):
        make_engine("local", workers=0)
    with pytest.raises(InputError, match="not one of"):
        make_engine("slurm")
    assert make_engine("local", workers=None, cpus_per_task=1000).workers == 1
