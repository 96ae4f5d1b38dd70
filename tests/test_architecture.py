"""The package's layers point one way (README, Architecture), and the command line starts light."""
import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "e2e_course"

# ground floor 0 ... face 6; a module may import from its own layer or any lower one
LAYERS = {
    0: ["_version", "errors", "controls", "presets", "files", "stats"],
    1: ["scenario", "camera", "dashcam", "render_process", "views", "env", "models", "backbones", "device", "distributed"],
    2: ["dataset", "preprocess", "augment", "balance", "data", "weights", "checkpoint", "features"],
    3: ["backends", "drivers", "gta"],
    4: ["loop"],
    5: ["recorder", "recorder_process", "collect", "record_human", "train", "evaluate", "benchmark", "diagnose", "explain", "saliency",
        "video", "figures", "report", "learning_curve", "iterate", "pipeline"],
    6: ["notebook", "exercises", "cli", "commands", "__init__", "__main__"],
}
LAYER_OF = {name: layer for layer, names in LAYERS.items() for name in names}


def top_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported(path: Path):
    """The package modules a file imports (top-level name), lazily imported ones included."""
    tree = ast.parse(path.read_text())
    depth = len(path.relative_to(PACKAGE).parts) - 1
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = list(path.relative_to(PACKAGE).parts[:depth - (node.level - 1)]) if node.level - 1 <= depth else []
            parts = base + (node.module.split(".") if node.module else [])
            names = [parts[0]] if parts else [a.name for a in node.names]
            yield from names
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("e2e_course."):
            yield node.module.split(".")[1]
        elif isinstance(node, ast.Import):
            yield from (a.name.split(".")[1] for a in node.names if a.name.startswith("e2e_course."))


def test_every_module_has_a_layer():
    modules = {top_name(p) for p in PACKAGE.rglob("*.py")}
    assert modules <= set(LAYER_OF), sorted(modules - set(LAYER_OF))


def test_no_import_runs_from_a_lower_layer_to_a_higher_one():
    upward = []
    for path in PACKAGE.rglob("*.py"):
        me = top_name(path)
        for name in imported(path):
            if name in LAYER_OF and LAYER_OF[name] > LAYER_OF[me]:
                upward.append(f"{path.relative_to(PACKAGE)} (layer {LAYER_OF[me]}) imports {name} "
                              f"(layer {LAYER_OF[name]})")
    assert upward == []


def test_help_imports_neither_torch_nor_highway_env():
    code = ("import sys; from e2e_course.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('MODULES', 'torch' in sys.modules, 'highway_env' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "MODULES False False" in out and "collect" in out and "pipeline" in out


MAX_FUNCTION_LINES = 80


def function_lengths():
    """(lines, "module:function") of every function and method in the package, longest first."""
    out = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.append((node.end_lineno - node.lineno + 1, f"{path.relative_to(PACKAGE)}:{node.name}"))
    return sorted(out, reverse=True)


def test_no_function_is_longer_than_a_lesson_can_show():
    lengths = function_lengths()
    assert len(lengths) > 100                                   # the walk found the package's functions
    too_long = [(n, where) for n, where in lengths if n > MAX_FUNCTION_LINES]
    assert not too_long, f"functions over {MAX_FUNCTION_LINES} lines: {too_long}"
