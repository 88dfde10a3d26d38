"""Same seed, same trajectory, whatever kernels this CPU would pick.

OpenBLAS chooses its kernels by CPU at load time, and numpy its SIMD loops. A controller that
let a 2-vector dot product go through BLAS gave another trajectory under AVX-512 kernels than
under AVX2 ones (docs/PERFORMANCE.md, "Reproducible across CPUs"). Here one run is repeated with
OpenBLAS forced to its oldest kernels and with numpy's dispatched SIMD loops switched off, as on
an older CPU. Where this machine's kernels agree anyway, the test cannot tell; on AVX-512 ones
(this VM), it failed before the dot products were written out.
"""

import hashlib
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(240)

# A crowded run (14 robots on the L): the contact guard and the adjacency scores decide often.
RUN = ["run", "--object", "L", "--robots", "14", "--seed", "3", "--duration", "40", "--no-laser"]
OLDER_CPUS = {
    "OpenBLAS's oldest kernels": {"OPENBLAS_CORETYPE": "Prescott"},
    # Names this numpy does not dispatch to (another architecture) are ignored.
    "numpy at its baseline SIMD": {
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"
    },
}


def trace_digest(tmp_path, name: str, env: dict[str, str]) -> str:
    trace = tmp_path / f"{name}.json"
    done = subprocess.run(
        [sys.executable, "-m", "swarm", *RUN, "--trace", str(trace), "--log-level", "WARNING"],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=200,
    )
    assert trace.exists(), done.stderr
    return hashlib.sha1(trace.read_bytes()).hexdigest()


def test_the_trajectory_does_not_depend_on_the_cpus_kernels(tmp_path):
    here = trace_digest(tmp_path, "here", {})
    for name, env in OLDER_CPUS.items():
        assert trace_digest(tmp_path, name.replace(" ", "-"), env) == here, name
