"""Native prints (mujoco-warp's solver warnings are Warp printf) stay off a command's stdout."""

import json
import subprocess
import sys

SCRIPT = """
import json, sys
import warp as wp
wp.config.log_level = wp.LOG_ERROR  # as batchlfd.kernels sets it
if sys.argv[1] == "redirect":
    from batchlfd.streams import native_prints_to_stderr
    native_prints_to_stderr()

@wp.kernel
def shout(a: wp.array(dtype=float)):
    wp.printf("linesearch iterations limit reached %d\\n", wp.tid())

wp.launch(shout, dim=2, inputs=[wp.zeros(2, dtype=float, device="cpu")], device="cpu")
wp.synchronize()
print(json.dumps({"rows": [1, 2]}))
"""


def _run(script, mode: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(script), mode], capture_output=True, text=True, timeout=600
    )


def test_native_prints_go_to_stderr_and_json_stays_on_stdout(tmp_path):
    script = tmp_path / "shout.py"  # Warp reads a kernel's source from its file
    script.write_text(SCRIPT)
    plain = _run(script, "plain")
    assert plain.returncode == 0, plain.stderr
    # The premise: without the redirect the kernel's printf lands on stdout.
    assert "linesearch" in plain.stdout
    fixed = _run(script, "redirect")
    assert fixed.returncode == 0, fixed.stderr
    assert json.loads(fixed.stdout) == {"rows": [1, 2]}
    assert fixed.stderr.count("linesearch iterations limit reached") == 2
