"""Every code block of README.md runs as written (issue 17, item 7): the Python blocks executed in a fresh
namespace, the shell blocks through bash with `jtether` the installed command line, each in an empty directory
where `examples/` is the repository's. The output the README shows for `jtether run` is checked line by line
against what the command prints: the same kinds of line, in the same order, and the same model and solver; and
what it wrote is read back.

The install block (`pip install`, `pytest`) is what CI itself runs, so it is not run again here. The default run
has `jtether run` (the default scene, and the output shown); the other blocks, a compile or more each (about
80 s of CPU in all on the 2-core machine), run with `-m slow`."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jtether as jt

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"^```(\w*)[ \t]*\n(.*?)^```[ \t]*$", README, flags=re.S | re.M)
PYTHON = [code for lang, code in BLOCKS if lang == "python"]
SHELL = [code for lang, code in BLOCKS if lang == "bash" and "pip install" not in code]
# The block after `jtether run`'s: the output the README shows for it.
SHOWN_RUN = next((code for (_, before), (lang, code) in zip(BLOCKS, BLOCKS[1:])
                  if before.strip() == "jtether run" and lang == ""), "")


def _ids(blocks, lang):
    """block 1, block 2, … in the README's order of all blocks, so an id names the same block while others change."""
    return [f"block {i + 1}" for i, (kind, _) in enumerate(BLOCKS) if kind == lang]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_the_readme_has_its_blocks():
    # The parse above found the README's examples (a README rewrite that broke the fences would skip them all).
    assert len(PYTHON) >= 6 and len(SHELL) >= 2 and SHOWN_RUN.startswith("scene")


@pytest.mark.slow
@pytest.mark.parametrize("code", PYTHON, ids=_ids(BLOCKS, "python"))
def test_python_block_runs(code, workdir, capsys):
    exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    assert capsys.readouterr().out.strip(), "a README example prints what it computed"


def _shell(code: str, cwd: Path) -> str:
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    script = f'jtether() {{ "{sys.executable}" -m jtether.cli "$@"; }}\nset -euo pipefail\n{code}'
    proc = subprocess.run(["bash", "-c", script], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


@pytest.mark.parametrize("code", [pytest.param(code, marks=[] if code.strip() == "jtether run" else pytest.mark.slow,
                                               id="jtether run" if code.strip() == "jtether run" else f"shell {i + 1}")
                                  for i, code in enumerate(SHELL)])
def test_shell_block_runs(code, workdir):
    out = _shell(code, workdir)
    if code.strip() != "jtether run":
        return
    # The shown output: the same lines in the same order, the same model and solver choice.
    kinds = lambda text: [line.split()[0] for line in text.splitlines() if line and not line.startswith("jtether:")]
    assert kinds(out) == kinds(SHOWN_RUN), out
    model_line = lambda text: next(line for line in text.splitlines() if line.startswith("model"))
    words = lambda line: re.sub(r"[-+]?\d[\d.e+-]*", "#", line)  # the words, numbers aside
    assert words(model_line(out)) == words(model_line(SHOWN_RUN)), (model_line(out), model_line(SHOWN_RUN))
    # What it wrote: the whole default scene, every save finite, and the figure.
    scene_file = jt.load_scene(Path(jt.__file__).parent / "default_scene.toml")
    traj = jt.Trajectory.load(workdir / "run.npz")
    assert traj.t.shape == (scene_file.run.n_saves,) and float(traj.t[-1]) == scene_file.run.t1
    assert np.all(np.isfinite(np.asarray(traj.positions))) and (workdir / "run.png").stat().st_size > 10_000
