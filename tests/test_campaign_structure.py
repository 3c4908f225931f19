"""tsr-campaign's structure: the modules along their concerns import each other without a circle, the CLI has
subcommands that --help lists, and `tsr-campaign FILE` still means `run FILE`."""
import ast
import subprocess
import sys
from pathlib import Path

import tsr_sil

PKG = Path(tsr_sil.__file__).parent
MODULES = sorted(p.stem for p in PKG.glob("campaign*.py"))
VENV_BIN = Path(sys.executable).parent


def _imports(name: str) -> set[str]:
    """tsr_sil modules that `name` imports, at the top or inside functions."""
    tree = ast.parse((PKG / f"{name}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:
                out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tsr_sil."):
            out.add(node.module.split(".")[1])
    return out


def test_the_campaign_modules_form_no_import_circle():
    graph = {m: _imports(m) & set(MODULES) for m in MODULES}
    assert {"campaign", "campaign_dispersions", "campaign_file", "campaign_runs", "campaign_store", "campaign_exec",
            "campaign_report", "campaign_figures"} <= set(MODULES)
    state = {}

    def visit(m, path):
        if state.get(m) == "done":
            return
        assert state.get(m) != "active", f"import circle: {' -> '.join(path + [m])}"
        state[m] = "active"
        for n in sorted(graph[m]):
            visit(n, path + [m])
        state[m] = "done"

    for m in MODULES:
        visit(m, [])
    assert not any("campaign" in deps for name, deps in graph.items() if name != "campaign"), graph  # the CLI is on top


def test_no_campaign_module_is_over_500_lines():
    sizes = {m: len((PKG / f"{m}.py").read_text().splitlines()) for m in MODULES}
    assert max(sizes.values()) <= 500, sizes


def test_help_lists_the_subcommands():
    out = subprocess.run([str(VENV_BIN / "tsr-campaign"), "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0
    for sub in ("run", "replay", "report"):
        assert sub in out.stdout.split("positional arguments")[1].split("options")[0], out.stdout


def test_a_bare_file_argument_means_run(tmp_path, capsys):
    from tsr_sil import campaign
    missing = tmp_path / "missing.yaml"
    assert campaign.main([str(missing)]) == 2
    assert "cannot read campaign file" in capsys.readouterr().err
    assert campaign.main(["run", str(missing)]) == 2
    assert "cannot read campaign file" in capsys.readouterr().err
