"""Our RTE / RRE / RPE (full) / ATE on TUM fr1_xyz equal those of evo's own command-line tools.

The evo CLIs (``evo_rpe``, ``evo_ape`` next to this Python) run once per configuration, in
parallel, with ``--save_results`` to a zip whose ``stats.json`` / ``*.npy`` hold full precision
(stdout prints 6 decimals only).  HOME points at a temporary folder, so evo's default settings are
used and nothing is written to the user's ~/.evo.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest

from eval_synthetic import FR1_EST, FR1_GT
from omnivo.eval.files import evaluate_files

pytestmark = pytest.mark.slow  # end to end: runs the evo command-line tools (skipped by `pytest -m "not slow"`)

EVO_BIN = Path(sys.executable).parent
EVO_TIMEOUT_S = 120
REL_TOL = 1e-6
STATS = ("rmse", "mean", "median", "max")
EVO_CONFIGS = {
    "rte_f1": ("evo_rpe", "-r", "trans_part", "-d", "1", "-u", "f"),
    "rre_f1": ("evo_rpe", "-r", "angle_deg", "-d", "1", "-u", "f"),
    "rpe_f1": ("evo_rpe", "-r", "full", "-d", "1", "-u", "f"),
    "rte_f1_sim3": ("evo_rpe", "-r", "trans_part", "-d", "1", "-u", "f", "-as"),
    "rpe_f1_sim3": ("evo_rpe", "-r", "full", "-d", "1", "-u", "f", "-as"),
    "rte_m01": ("evo_rpe", "-r", "trans_part", "-d", "0.1", "-u", "m"),
    "rre_m01": ("evo_rpe", "-r", "angle_deg", "-d", "0.1", "-u", "m"),
    "rpe_m01": ("evo_rpe", "-r", "full", "-d", "0.1", "-u", "m"),
    "ate_se3": ("evo_ape", "-r", "trans_part", "-a"),
    "ate_sim3": ("evo_ape", "-r", "trans_part", "-as"),
    "ate_none": ("evo_ape", "-r", "trans_part"),
}
CASES = {
    # (align, delta, delta_unit): evo configurations giving (RTE, RRE, RPE full, ATE)
    ("se3", 1, "f"): ("rte_f1", "rre_f1", "rpe_f1", "ate_se3"),
    ("none", 1, "f"): ("rte_f1", "rre_f1", "rpe_f1", "ate_none"),
    ("sim3", 1, "f"): ("rte_f1_sim3", "rre_f1", "rpe_f1_sim3", "ate_sim3"),  # an angle does not depend on scale
    ("se3", 0.1, "m"): ("rte_m01", "rre_m01", "rpe_m01", "ate_se3"),
}


@pytest.fixture(scope="module")
def evo_results(tmp_path_factory):
    """Config name → (stats dict, error_array, timestamps) from evo's result zips."""
    if not (Path(FR1_GT).is_file() and Path(FR1_EST).is_file()):
        pytest.skip("TUM fr1_xyz trajectories not in ../shared/data/trajectories")
    if not (EVO_BIN / "evo_rpe").is_file():
        pytest.skip(f"evo command-line tools not installed in {EVO_BIN}")
    tmp = tmp_path_factory.mktemp("evo")
    env = {**os.environ, "HOME": str(tmp), "MPLBACKEND": "Agg"}
    # evo creates ~/.evo/settings.json on first import, racily: do it once before the parallel runs.
    subprocess.run([sys.executable, "-c", "import evo.tools.settings"], env=env, check=True, timeout=EVO_TIMEOUT_S)
    procs = {
        name: subprocess.Popen(
            [str(EVO_BIN / tool), "tum", FR1_GT, FR1_EST, *opts, "--save_results", str(tmp / f"{name}.zip"),
             "--no_warnings"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        for name, (tool, *opts) in EVO_CONFIGS.items()
    }
    results = {}
    for name, proc in procs.items():
        output, _ = proc.communicate(timeout=EVO_TIMEOUT_S)
        assert proc.returncode == 0, f"{EVO_CONFIGS[name]} failed:\n{output}"
        with zipfile.ZipFile(tmp / f"{name}.zip") as archive:
            stats = json.loads(archive.read("stats.json"))
            errors, stamps = (np.load(BytesIO(archive.read(f"{a}.npy"))) for a in ("error_array", "timestamps"))
        results[name] = (stats, errors, stamps)
    return results


@pytest.mark.parametrize("case", list(CASES), ids=lambda c: f"{c[0]}-{c[1]}{c[2]}")
def test_equal_to_evo_cli(evo_results, case):
    align, delta, unit = case
    ours = evaluate_files(FR1_GT, FR1_EST, delta=delta, delta_unit=unit, align=align)
    for series, config in zip((ours.rte, ours.rre, ours.rpe_full, ours.ate), CASES[case]):
        stats, errors, stamps = evo_results[config]
        for stat in STATS:
            assert getattr(series.stats, stat) == pytest.approx(stats[stat], rel=REL_TOL), (config, stat)
        assert series.stats.count == errors.size
        np.testing.assert_allclose(series.values, errors, rtol=REL_TOL, atol=1e-12)
        np.testing.assert_array_equal(series.stamps, stamps)

