"""The install gives a working Jupyter course: JupyterLab opens it and progress bars are widgets."""
import shutil
import subprocess
import sys


def test_jupyter_lab_and_widgets_are_installed():
    lab = shutil.which("jupyter")
    assert lab, "jupyter is not on PATH: install with `pip install -r environment.txt`"
    out = subprocess.run([lab, "lab", "--version"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip()[0].isdigit(), out.stderr
    code = "import ipywidgets, tqdm.auto; print(ipywidgets.__version__)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).returncode == 0


def test_one_dependency_list():
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    lines = [ln.strip() for ln in (root / "environment.txt").read_text().splitlines()
             if ln.strip() and not ln.startswith("#")]
    assert lines == ["-e .[notebook,test]"]
    text = (root / "pyproject.toml").read_text()
    assert "<=" not in text.split("[project.optional-dependencies]")[0]      # floors, no caps copied from a machine
    assert 'license = "MIT"' in text and (root / "LICENSE").is_file() and (root / "e2e_course" / "py.typed").is_file()
