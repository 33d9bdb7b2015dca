"""tugswarm.core.filterpy_import: filterpy's own EKF, without scipy.stats until something uses filterpy.stats.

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
        assert not {"scipy.stats", "scipy.spatial", "scipy.ndimage"} & set(sys.modules), "imported at start-up"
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
