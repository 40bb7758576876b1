"""The documentation site builds with `mkdocs build --strict` (warnings fail it),
every page is in the navigation, the API reference renders the public objects,
and the code in the pages is valid Python."""

import ast
import os
import re
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")


def _pages():
  for folder, _, files in os.walk(DOCS):
    for f in files:
      if f.endswith(".md"):
        yield os.path.relpath(os.path.join(folder, f), DOCS)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
  pytest.importorskip("mkdocs", reason="the docs extra: pip install -e '.[docs]'")
  out = tmp_path_factory.mktemp("site")
  env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}   # Material's banner, not ours
  proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                         "--site-dir", str(out)], cwd=ROOT, env=env,
                        capture_output=True, text=True, timeout=300)
  log = proc.stdout + proc.stderr
  assert proc.returncode == 0, f"mkdocs build --strict failed:\n{log[-6000:]}"
  return out, log


def test_every_page_is_built_and_in_the_nav(site):
  out, log = site
  assert "not included in the \"nav\"" not in log, log
  assert "WARNING" not in log, log
  for page in _pages():
    html = page[:-3] + "/index.html" if page != "index.md" else "index.html"
    assert (out / html).exists(), page
  assert (out / "multihost" / "index.html").exists()


@pytest.mark.parametrize("page, objects", [
    ("api/jaxrl", ["jaxrl.training.train", "jaxrl.training.TrainResult.export",
                   "jaxrl.training.TrainResult.save", "jaxrl.functional.make_train",
                   "jaxrl.saving.load", "jaxrl.algorithms.ALGORITHMS",
                   "jaxrl.compiled.clear"]),
    ("api/planning", ["jaxrl.planning.value_iteration.value_iteration",
                      "jaxrl.planning.finite_horizon.finite_horizon",
                      "jaxrl.planning.linear_program.lp_solve"]),
    ("api/sweeps", ["jaxrl.sweeps.sweep.sweep", "jaxrl.sweeps.sweep.SweepResult",
                    "jaxrl.sweeps.wandb_log.options", "jaxrl.sweeps.space.LogUniform"]),
    ("api/schedulers", ["jaxrl.sweeps.schedulers.PBT", "jaxrl.sweeps.schedulers.Halving"]),
    ("api/export", ["jaxrl.export.export_policy", "jaxrl.export.load_policy"]),
    ("api/video", ["jaxrl.video.render_episodes"]),
    ("api/envs", ["envs.make", "envs.wrappers.AutoReset", "envs.mdp.TabularMDP",
                  "envs.tabular.inventory.inventory"]),
    ("api/gymnasium_env", ["envs.gymnasium_env.to_gymnasium",
                           "envs.gymnasium_env.to_gymnasium_vector"]),
])
def test_api_reference_renders_the_docstrings(site, page, objects):
  html = (site[0] / page / "index.html").read_text()
  for name in objects:
    assert f'id="{name}"' in html, f"{name} missing from {page}"
  assert html.count('class="doc doc-contents') >= len(objects)


def test_code_in_the_pages_is_python():
  blocks = 0
  for page in _pages():
    text = open(os.path.join(DOCS, page), encoding="utf-8").read()
    for code in re.findall(r"```python\n(.*?)```", text, flags=re.S):
      blocks += 1
      try:
        ast.parse(textwrap.dedent(code))
      except SyntaxError as e:
        raise AssertionError(f"{page}: a python block does not parse: {e}\n{code}")
  assert blocks >= 15


def test_examples_page_shows_the_learner_as_the_script_has_it():
  page = open(os.path.join(DOCS, "examples.md"), encoding="utf-8").read()
  snippet = page.split("```python\n", 1)[1].split("```", 1)[0]
  script = open(os.path.join(ROOT, "examples", "own_learner.py"), encoding="utf-8").read()
  lines = [l for l in snippet.splitlines() if l.strip()]
  assert len(lines) >= 20
  for line in lines:
    assert line in script, f"docs/examples.md shows a line own_learner.py lacks: {line!r}"
