"""The command lines: pyproject's console scripts name the `main`s of `jaxnav.cli`, eval.py and
train.py are thin wrappers that keep the help text, and the shipped policies are found from any
folder inside the clone, or named in one line where they are not."""
import ast
import os
import tomllib

import pytest

from jaxnav.cli import evaluate, peer_agents, train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_console_scripts_run_the_cli_mains():
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        scripts = tomllib.load(f)["project"]["scripts"]
    assert scripts == {"jaxnav-train": "jaxnav.cli.train:main", "jaxnav-eval": "jaxnav.cli.evaluate:main",
                       "jaxnav-peers": "jaxnav.cli.peer_agents:main"}
    assert evaluate.main.__module__ == "jaxnav.cli.evaluate" and train.main.__module__ == "jaxnav.cli.train"
    assert peer_agents.main.__module__ == "jaxnav.cli.peer_agents"


def test_the_peer_command_refuses_a_bad_run_before_training(tmp_path, capsys):
    pytest.importorskip("rejax")
    assert peer_agents.main(["--agent", "ppo", "--steps", "1000", "--out", str(tmp_path / "run")]) == 2
    assert "total_steps (1000) must be a multiple of" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_the_peer_command_names_the_extra_when_rejax_is_missing():
    import subprocess
    import sys

    code = ("import sys; sys.modules['rejax'] = None\n"  # `import rejax` now raises ImportError
            "from jaxnav.cli import peer_agents\n"
            "sys.exit(peer_agents.main(['--out', 'nowhere']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "pip install 'jaxnav[peers]'" in out.stderr, out.stderr[-2000:]


@pytest.mark.parametrize("script,module", [("eval.py", evaluate), ("train.py", train),
                                           ("scripts/peer_agents.py", peer_agents)])
def test_the_top_level_commands_are_thin_wrappers_with_the_help_text(script, module):
    tree = ast.parse(open(os.path.join(ROOT, script)).read())
    doc = ast.get_docstring(tree, clean=False)
    # The help text is the module's docstring (argparse's description); the wrapper's opens with
    # the same usage line and names the module instead of repeating the rest.
    assert doc.splitlines()[0] == module.__doc__.splitlines()[0] and f"`{module.__name__}`" in doc
    imports = [n for n in tree.body if isinstance(n, ast.ImportFrom)]
    assert [(n.module, [a.name for a in n.names]) for n in imports] == [(module.__name__, ["main"])]
    assert len(tree.body) <= 4  # docstring, import sys, the import of main, the __main__ guard


def test_the_shipped_policies_are_found_from_any_folder_inside_the_clone(monkeypatch):
    shipped = os.path.join(ROOT, evaluate.SHIPPED)
    if not os.path.isdir(shipped):
        pytest.skip("no shipped policies beside this checkout")
    for folder in (ROOT, os.path.join(ROOT, "docs"), os.path.join(ROOT, "jaxnav", "cli")):
        monkeypatch.chdir(folder)
        found = evaluate.shipped_policies()
        assert not os.path.isabs(found)  # relative: eval.json names no machine's path
        assert os.path.samefile(found, shipped)
    monkeypatch.chdir(ROOT)
    assert evaluate.shipped_policies() == evaluate.SHIPPED  # from the root, the path eval.json always had


def test_a_missing_shipped_folder_says_in_one_line_where_they_are(tmp_path, monkeypatch, capsys):
    nowhere = str(tmp_path / "results" / "policies" / "v2")
    monkeypatch.setattr(evaluate, "DEFAULT_POLICIES", nowhere)
    assert evaluate.main(["--episodes", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and evaluate.SHIPPED in err and "git repository" in err, err
    assert evaluate.main(["--episodes", "2", "--policies", str(tmp_path / "other")]) == 2
    assert "git repository" not in capsys.readouterr().err  # a folder asked for by name is only missing
