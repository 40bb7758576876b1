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
    # the public names: jaxrl.train, not jaxrl.training.train
    ("api/jaxrl", ["jaxrl.train", "jaxrl.TrainResult.export", "jaxrl.TrainResult.save",
                   "jaxrl.make_train", "jaxrl.load", "jaxrl.ALGORITHMS",
                   "jaxrl.runtime.compiled.clear"]),
    ("api/planning", ["jaxrl.value_iteration", "jaxrl.finite_horizon", "jaxrl.lp_solve",
                      "jaxrl.DPResult"]),
    ("api/sweeps", ["jaxrl.sweep", "jaxrl.SweepResult", "jaxrl.sweeps.load_best",
                    "jaxrl.sweeps.wandb_log.options", "jaxrl.sweeps.space.LogUniform"]),
    ("api/schedulers", ["jaxrl.sweeps.schedulers.PBT", "jaxrl.sweeps.schedulers.Halving"]),
    ("api/export", ["jaxrl.policy_io.export.export_policy", "jaxrl.policy_io.export.load_policy"]),
    ("api/video", ["jaxrl.policy_io.video.render_episodes"]),
    ("api/envs", ["envs.make", "envs.wrappers.AutoReset", "envs.mdp.TabularMDP",
                  "envs.tabular.inventory.inventory"]),
    ("api/gymnasium_env", ["envs.gymnasium_env.to_gymnasium",
                           "envs.gymnasium_env.to_gymnasium_vector",
                           "envs.gymnasium_registration.register_gymnasium"]),
])
def test_api_reference_renders_the_docstrings(site, page, objects):
  html = (site[0] / page / "index.html").read_text()
  for name in objects:
    assert f'id="{name}"' in html, f"{name} missing from {page}"
  assert html.count('class="doc doc-contents') >= len(objects)


def test_train_result_attributes_render_one_row_each(site):
  html = (site[0] / "api" / "jaxrl" / "index.html").read_text()
  start = html.index('id="jaxrl.TrainResult"')
  table = html[html.index("Attributes:", start):]
  table = table[:table.index("</table>")]
  names = re.findall(r"<td><code>(?:<span[^>]*>)?(\w+)(?:</span>)?</code></td>", table)
  assert names == ["algo", "env_name", "config", "hparams", "state", "metrics",
                   "num_seeds", "env", "env_params", "spec", "env_key", "env_kwargs"]


def test_the_settings_reference_is_a_table_per_learner(site):
  from jaxrl.algorithms import ALGORITHMS
  html = (site[0] / "reference" / "settings" / "index.html").read_text()
  assert html.count("<table>") == len({s.config_cls for s in ALGORITHMS.values()})
  for spec in ALGORITHMS.values():
    for cls in (spec.config_cls, spec.hparams_cls):
      for name in cls.__dataclass_fields__:
        assert f"<td><code>{name}</code></td>" in html, name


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
