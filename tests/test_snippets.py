"""The README's and the docs' python snippets run as pasted: each page's blocks, in
order, in one namespace (as a user pastes a guide), use no name they do not define
or import; the exact-DP ones (seconds, no training) are run."""

import builtins
import os
import re
import symtable
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# docs/examples.md shows an excerpt of examples/own_learner.py (test_docs checks
# every line against the script, which test_examples runs)
EXCERPTS = {"docs/examples.md"}


def _pages() -> list[str]:
  pages = ["README.md"]
  for folder, _, files in os.walk(os.path.join(ROOT, "docs")):
    pages += [os.path.relpath(os.path.join(folder, f), ROOT) for f in files
              if f.endswith(".md")]
  return sorted(pages)


def _blocks(page: str) -> list[str]:
  text = open(os.path.join(ROOT, page), encoding="utf-8").read()
  return [textwrap.dedent(b) for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)]


def undefined(code: str) -> set[str]:
  """Names the code reads at module level (or as globals in its functions) that it
  neither assigns nor imports, and that are no builtins."""
  top = symtable.symtable(code, "<snippet>", "exec")
  defined = {s.get_name() for s in top.get_symbols() if s.is_assigned() or s.is_imported()}
  missing = set()

  def walk(table):
    for s in table.get_symbols():
      name = s.get_name()
      if (s.is_referenced() and (table is top or s.is_global()) and name not in defined
          and not hasattr(builtins, name)):
        missing.add(name)
    for child in table.get_children():
      walk(child)
  walk(top)
  return missing


def test_the_check_finds_a_name_used_before_it_is_defined():
  assert undefined("import numpy as np\nres.policy(obs)\n") == {"res", "obs"}
  assert undefined("def f():\n  return P\nP = 1\n") == set()
  assert undefined("[x for x in range(3)]\nlambda g: g + h\n") == {"h"}


@pytest.mark.parametrize("page", [p for p in _pages() if p not in EXCERPTS])
def test_every_snippet_defines_what_it_uses(page):
  code = ""
  for i, block in enumerate(_blocks(page)):
    code += block + "\n"
    missing = undefined(code)
    assert not missing, (f"{page}, python block {i + 1}: {sorted(missing)} used but "
                         "never defined or imported on the page up to there")


@pytest.mark.optimized
@pytest.mark.parametrize("page", ["README.md", "docs/guides/exact-dp.md"])
def test_the_exact_dp_snippets_run_as_pasted(page):
  blocks = _blocks(page)
  if page == "README.md":
    blocks = blocks[:1]   # the model and planning block (the others train)
  namespace: dict = {}
  for block in blocks:
    exec(compile(block, page, "exec"), namespace)   # noqa: S102  (the docs' own code)
  assert "mdp" in namespace
