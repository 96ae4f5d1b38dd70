"""Every bench script still imports what it uses: a renamed module breaks a bench silently, since
nothing else runs them. One interpreter loads them all (their ``main`` does not run on import)."""
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench"
LOAD_ALL = """
import importlib.util, sys, traceback
sys.path.insert(0, sys.argv[1])
for path in sys.argv[2:]:
    spec = importlib.util.spec_from_file_location("bench_" + path.rsplit("/", 1)[-1][:-3], path)
    try:
        spec.loader.exec_module(importlib.util.module_from_spec(spec))
    except Exception:
        print(path, traceback.format_exc(limit=-1).strip().splitlines()[-1])
"""


def test_every_bench_script_imports():
    scripts = sorted(str(p) for p in BENCH.glob("*.py"))
    assert len(scripts) >= 20
    done = subprocess.run([sys.executable, "-c", LOAD_ALL, str(BENCH), *scripts], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout == "", done.stdout
