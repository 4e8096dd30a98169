"""The CUDA code path compiles: every Warp module of the RBC cell's run, built for sm_90 (H100, H200) by
the NVRTC inside Warp, on a machine with no GPU (tools/compile_cuda.py). CUDA compile errors would
otherwise first show on a GPU machine."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import warp as wp

ROOT = Path(__file__).resolve().parent.parent


def nvrtc_available() -> bool:
    wp.init()
    from warp._src.context import runtime

    return runtime.toolkit_version is not None


@pytest.mark.skipif(not nvrtc_available(), reason="this Warp build has no NVRTC (CPU-only build)")
def test_every_module_of_the_rbc_run_compiles_for_sm90(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "tools/compile_cuda.py"), str(ROOT / "scenes/dld_rbc.toml"),
                          "--arch", "90", "--cache", str(tmp_path)], capture_output=True, text=True, timeout=900)
    summary = json.loads([line for line in out.stdout.splitlines() if line.startswith("{")][-1])
    assert out.returncode == 0 and summary["failed"] == [], out.stdout[-3000:] + out.stderr[-3000:]
    # the SDPD density and force kernels of the cell's variant, the membrane, bounce and walls
    assert summary["modules_compiled"] >= 15
    cubins = {p.name.split("_")[1] for p in tmp_path.rglob("*.sm90.cubin")}
    # where WARP_CACHE_PATH=tmp_path makes this Warp look for them: tmp_path/<version>/<module>/
    assert all(p.relative_to(tmp_path).parts[0] == wp.config.version for p in tmp_path.rglob("*.sm90.cubin"))
    assert {"density", "force"} <= cubins and summary["warpdld_path"] == str(ROOT / "warpdld")
