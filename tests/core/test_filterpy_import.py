"""tugswarm.core.filterpy_import: filterpy's own EKF, without scipy.stats (or scipy.linalg) until something uses them.

Each check runs in a fresh interpreter (what is imported is a property of the whole process).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(code: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_core_imports_filterpys_ekf_without_scipy_stats_and_the_filter_still_works() -> None:
    out = _run("""
        import sys
        import numpy as np
        import tugswarm.core.node  # everything the daemon's core imports
        import filterpy.kalman.EKF
        from tugswarm.core.kalman import ExtendedKalmanFilter
        assert ExtendedKalmanFilter is filterpy.kalman.EKF.ExtendedKalmanFilter
        assert not {"scipy.stats", "scipy.spatial", "scipy.ndimage", "scipy.linalg", "scipy.special"} & set(sys.modules), \
            "imported at start-up"
        ekf = ExtendedKalmanFilter(dim_x=2, dim_z=1)
        ekf.x = np.array([0.0, 1.0]); ekf.P = np.eye(2); ekf.R = np.array([[0.5]])
        ekf.F = np.array([[1.0, 0.1], [0.0, 1.0]]); ekf.Q = 0.01 * np.eye(2)
        ekf.predict()
        ekf.update(np.array([0.3]), lambda x: np.array([[1.0, 0.0]]), lambda x: x[:1])
        assert "scipy.stats" not in sys.modules, "an update must not need scipy.stats"
        ll = ekf.log_likelihood  # the one use of filterpy.stats: loads the real module now
        from scipy.stats import multivariate_normal
        want = multivariate_normal.logpdf(ekf.y, cov=ekf.S, allow_singular=True)
        assert abs(ll - want) < 1e-12, (ll, want)
        import filterpy.stats
        assert type(filterpy.stats).__name__ == "module" and sys.modules["filterpy.stats"] is filterpy.stats
        assert filterpy.stats.gaussian(0.0, 0.0, 1.0) > 0.39
        print("ok")
    """)
    assert out.strip() == "ok"


def test_any_other_attribute_of_filterpy_stats_loads_the_real_module() -> None:
    out = _run("""
        import sys
        import tugswarm.core.kalman
        import filterpy
        assert "scipy.stats" not in sys.modules
        print(round(filterpy.stats.gaussian(1.0, 1.0, 4.0), 6))  # through the deferred module's __getattr__
        assert "scipy.stats" in sys.modules and type(sys.modules["filterpy.stats"]).__name__ == "module"
    """)
    assert out.strip() == "0.199471"


def test_the_deferred_discrete_bayes_loads_on_use() -> None:
    out = _run("""
        import sys
        import numpy as np
        import tugswarm.core.kalman
        import filterpy.discrete_bayes as db
        assert "scipy.ndimage" not in sys.modules
        print(db.normalize(np.array([1.0, 3.0])).tolist())
        assert "scipy.ndimage" in sys.modules
    """)
    assert out.strip() == "[0.25, 0.75]"


def test_filterpy_imported_first_is_left_alone() -> None:
    out = _run("""
        import sys
        import filterpy.stats
        real = sys.modules["filterpy.stats"]
        import tugswarm.core.kalman
        assert sys.modules["filterpy.stats"] is real
        print("ok")
    """)
    assert out.strip() == "ok"


def test_scipy_linalg_loads_when_filterpys_ekf_first_needs_it() -> None:
    out = _run("""
        import sys
        import numpy as np
        import tugswarm.core.node
        import filterpy.kalman.EKF
        assert "scipy.linalg" not in sys.modules, "the stand-in must be gone from sys.modules after filterpy's import"
        ekf = filterpy.kalman.EKF.ExtendedKalmanFilter(dim_x=2, dim_z=1)
        ekf.x = np.array([0.0, 1.0]); ekf.P = np.eye(2); ekf.R = np.array([[0.5]])
        ekf.update(np.array([0.3]), lambda x: np.array([[1.0, 0.0]]), lambda x: x[:1])  # linalg.inv inside
        import scipy.linalg
        assert type(scipy.linalg).__name__ == "module" and sys.modules["scipy.linalg"] is scipy.linalg
        # The EKF module's `linalg` reaches the real module: its functions forward, anything else is the real attribute.
        assert filterpy.kalman.EKF.linalg.LinAlgError is scipy.linalg.LinAlgError
        assert np.array_equal(filterpy.kalman.EKF.linalg.inv(ekf.S), scipy.linalg.inv(ekf.S))
        assert np.allclose(ekf.SI, scipy.linalg.inv(ekf.S)) and abs(ekf.x[0] - 0.3 / 1.5 * 1.0) < 1e-12
        print("ok")
    """)
    assert out.strip() == "ok"


def test_an_import_of_scipy_linalg_after_the_core_is_the_real_module() -> None:
    out = _run("""
        import sys
        import tugswarm.core.kalman
        from scipy.linalg import cholesky, block_diag  # someone else in the process
        import scipy.linalg
        assert cholesky is scipy.linalg._decomp_cholesky.cholesky and block_diag.__module__.startswith("scipy.linalg")
        print("ok")
    """)
    assert out.strip() == "ok"


def test_filterpys_functions_taken_from_scipy_linalg_at_import_still_work() -> None:
    # filterpy's modules did `from scipy.linalg import cholesky` (sigma points, UKF), `block_diag` (common):
    # they hold forwarders to the real functions, which load scipy.linalg on the first call.
    out = _run("""
        import sys
        import numpy as np
        import tugswarm.core.kalman
        from filterpy.common import Q_discrete_white_noise, block_diag as common_block_diag
        from filterpy.kalman import MerweScaledSigmaPoints
        assert "scipy.linalg" not in sys.modules
        sigmas = MerweScaledSigmaPoints(2, alpha=0.1, beta=2.0, kappa=1.0).sigma_points(np.zeros(2), np.diag([4.0, 1.0]))
        assert "scipy.linalg" in sys.modules
        import scipy.linalg
        want = scipy.linalg.cholesky(np.diag([4.0, 1.0]) * (0.1**2 * 3.0 - 2.0 + 2.0))
        assert np.allclose(sigmas[1], want[0]), (sigmas, want)
        Q = Q_discrete_white_noise(2, dt=0.1, var=1.0, block_size=2)  # block_diag inside
        assert Q.shape == (4, 4) and np.allclose(Q[:2, :2], Q[2:, 2:])
        assert np.array_equal(common_block_diag(np.eye(1), np.eye(1)), np.eye(2))
        print("ok")
    """)
    assert out.strip() == "ok"
