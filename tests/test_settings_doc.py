"""docs/reference/settings.md is generated from the learners' Config and HParams:
the committed page is the generator's text, and every field has a row and a meaning."""

import dataclasses
import os

import pytest

from jaxrl import settings_doc
from jaxrl.algorithms import ALGORITHMS
from envs import catalog


@pytest.fixture(scope="module")
def page():
  return settings_doc.settings_markdown()


def _sections(text: str) -> dict:
  """{learner name: its section} ("## `q_learning` and `sarsa`" gives both)."""
  out = {}
  for chunk in text.split("\n## ")[1:]:
    heading, body = chunk.split("\n", 1)
    for name in heading.split(" and "):
      out[name.strip("`")] = body
  return out


def test_the_committed_page_is_the_generated_one(page):
  with open(settings_doc.PAGE, encoding="utf-8") as f:
    committed = f.read()
  assert committed == page, (f"{os.path.relpath(settings_doc.PAGE)} is out of date "
                             f"with the learners' Config/HParams: regenerate it with "
                             f"`{settings_doc.COMMAND}`")


def test_every_field_has_a_row_with_a_meaning(page):
  sections = _sections(page)
  assert set(sections) == set(ALGORITHMS)
  for algo, spec in ALGORITHMS.items():
    for cls in (spec.config_cls, spec.hparams_cls):
      docs = settings_doc.field_docs(cls)
      for f in dataclasses.fields(cls):
        assert docs.get(f.name), f"{cls.__module__}.{cls.__name__}.{f.name} has no " \
            "comment: give it one at its field (read by jaxrl.settings_doc)"
        assert f"\n| `{f.name}` |" in sections[algo], (algo, f.name)


def test_rows_show_type_default_per_env_defaults_and_meaning():
  rows = {s.name: s for s in settings_doc.settings(ALGORITHMS["ppo"])}
  assert rows["num_envs"][:4] == ("num_envs", "static", "int", 4)
  assert rows["lr"].kind == "traced" and rows["lr"].type == "float"
  assert rows["num_steps"].meaning == "rollout length per env and update"
  # Every registry name's tuned value is kept, as `defaults(env)` gives it.
  for algo, spec in ALGORITHMS.items():
    for s in settings_doc.settings(spec):
      for name in catalog.names():
        tuned = spec.defaults(name)
        assert s.per_env.get(name, s) == tuned.get(s.name, s), (algo, s.name, name)


def test_per_env_text_groups_a_family_and_names_the_exceptions():
  names = ["brax/ant", "brax/hopper", "brax/reacher", "gymnax/Pendulum-v1",
           "gymnax/CartPole-v1"]
  text = settings_doc.per_env_text
  # Every Brax env has a value: the commonest stands for the family, the others
  # follow (one equal to the class default too); gymnax: only those that differ.
  tuned = {"brax/ant": 3e-4, "brax/hopper": 1e-3, "brax/reacher": 1e-3,
           "gymnax/Pendulum-v1": 0.01}
  assert text(tuned, 3e-4, names) == ("`brax/*`: `0.001`; `brax/ant`: `3e-4`; "
                                      "`gymnax/Pendulum-v1`: `0.01`")
  # A family's commonest value that is the class default is not repeated.
  assert text({"brax/ant": 8, "brax/hopper": 4, "brax/reacher": 4}, 4, names) == \
      "`brax/ant`: `8`"
  assert text({"brax/ant": 8, "brax/hopper": 8}, 4, names) == \
      "`brax/ant`, `brax/hopper`: `8`"
  assert text({"brax/ant": 4}, 4, names) == text({}, 4, names) == ""


def test_values_as_python_spells_them():
  cases = {500_000: "500_000", 128: "128", 2.5e-4: "2.5e-4", 3e-4: "3e-4",
           0.99: "0.99", 250_000.0: "250_000.0", -0.5: "-0.5", True: "True",
           None: "None", (64, 64): "(64, 64)", (): "()", "tanh": '"tanh"'}
  for v, want in cases.items():
    assert settings_doc.value(v) == want, v


@dataclasses.dataclass
class _Commented:
  a: int = 1          # at the end of the line
                      # and continued under it
  # the block right above
  # a field without its own
  b: float = 2.0
  c: str = "x"
  d: tuple = (        # a default over two lines
      1, 2)           # ends here


def test_field_docs_reads_the_comments_at_each_field():
  assert settings_doc.field_docs(_Commented) == {
      "a": "at the end of the line and continued under it",
      "b": "the block right above a field without its own", "c": "",
      "d": "a default over two lines ends here"}


def test_the_page_is_in_the_nav_and_the_command_writes_it(tmp_path, monkeypatch):
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  with open(os.path.join(root, "mkdocs.yml"), encoding="utf-8") as f:
    assert "reference/settings.md" in f.read()
  monkeypatch.setattr(settings_doc, "PAGE", str(tmp_path / "reference" / "settings.md"))
  monkeypatch.setattr(settings_doc, "settings_markdown", lambda: "# page\n")
  assert settings_doc.main(["--write"]) == 0
  assert (tmp_path / "reference" / "settings.md").read_text() == "# page\n"
