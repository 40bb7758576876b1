"""The settings reference page, generated from the learners so that it cannot drift.

For every learner of `jaxrl.algorithms.ALGORITHMS`: each field of its static
`Config` and traced `HParams` with its type, its default, the per-env defaults its
module's `defaults(env_name)` gives for the registry's names (`envs.catalog`), and
one line of meaning read from the field's comment in the learner's source: the
comment ending the field's line (continued on comment lines indented under it), or
else the comment block right above the field. tests/test_settings_doc.py checks
that the committed page is this text.

    python -m jaxrl.settings_doc --write      # regenerates docs/reference/settings.md
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import io
import os
import sys
import tokenize
from typing import Any, NamedTuple, Optional, Sequence

from envs import catalog

PAGE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                    "docs", "reference", "settings.md")
COMMAND = "python -m jaxrl.settings_doc --write"

_INTRO = f"""\
# Settings reference

Every learner's settings, as `jaxrl.train(algo, env, **settings)`, `jaxrl.sweep`
and `jaxrl train --set name=value` take them. *Static* settings (the learner's
`Config`) fix shapes and loop counts: a new value compiles a new program.
*Traced* ones (its `HParams`) are pytree leaves: a new value reuses the compiled
program, and a sweep vmaps over them. The arguments of `jaxrl.train` itself
(seeds, `env_kwargs`, `init`, ...) are on the [`jaxrl` page](../api/jaxrl.md).

**Per-env defaults** are a learner's tuned settings for some registry envs (its
module's `defaults(env_name)`): they replace the default for that env, and a
setting you pass replaces them. `brax/*` stands for every Brax env; the envs
named after it in the same cell have their own value.

Generated from the learners' `Config` and `HParams` (each meaning is the comment
at its field) by `{COMMAND}`; do not edit it by hand.
"""


class Setting(NamedTuple):
  """One row of the page."""
  name: str
  kind: str                 # "static" (Config) or "traced" (HParams)
  type: str
  default: Any
  per_env: dict             # env name -> its tuned value, where it has one
  meaning: str


def field_docs(cls: type) -> dict[str, str]:
  """{field: meaning} of a dataclass, from the comments at its fields in its source
  (see the module docstring); "" for a field without one."""
  path = inspect.getsourcefile(cls)
  with open(path, encoding="utf-8") as f:
    source = f.read()
  lines = source.splitlines()
  comments = {}   # line number -> (column, text)
  for tok in tokenize.generate_tokens(io.StringIO(source).readline):
    if tok.type == tokenize.COMMENT:
      comments[tok.start[0]] = (tok.start[1], tok.string.lstrip("#").strip())

  def own_line(row: int) -> bool:   # a comment alone on its line
    return row in comments and lines[row - 1].lstrip().startswith("#")

  node = ast.parse(source)
  for part in cls.__qualname__.split("."):   # a nested class: Outer.Inner
    node = next(n for n in node.body if isinstance(n, ast.ClassDef) and n.name == part)
  docs = {}
  for stmt in node.body:
    if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
      continue
    col = stmt.col_offset
    parts = [comments[r][1] for r in range(stmt.lineno, stmt.end_lineno + 1)
             if r in comments]
    if parts:
      row = stmt.end_lineno + 1
      while own_line(row) and comments[row][0] > col:
        parts.append(comments[row][1])
        row += 1
    else:
      row = stmt.lineno - 1
      while own_line(row) and comments[row][0] == col:
        parts.insert(0, comments[row][1])
        row -= 1
    docs[stmt.target.id] = " ".join(p for p in parts if p)
  return docs


def settings(spec: Any, env_names: Optional[Sequence[str]] = None) -> list[Setting]:
  """The rows of one learner (a `jaxrl.algorithms.AlgoSpec`): its Config's fields,
  then its HParams'."""
  env_names = catalog.names() if env_names is None else env_names
  tuned = {name: spec.defaults(name) for name in env_names}
  rows = []
  for kind, cls in (("static", spec.config_cls), ("traced", spec.hparams_cls)):
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
      default = (f.default if f.default is not dataclasses.MISSING
                 else f.default_factory())
      per_env = {name: d[f.name] for name, d in tuned.items() if f.name in d}
      rows.append(Setting(f.name, kind, _type(f, kind), default, per_env,
                          docs.get(f.name, "")))
  return rows


def _type(f: dataclasses.Field, kind: str) -> str:
  # Traced settings are numbers, float32 leaves on device (`algorithms.as_leaves`).
  if kind == "traced":
    return "float"
  return f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))


def value(v: Any) -> str:
  """A setting's value as Python spells it, large integers with underscores and
  small floats in e-notation (500_000, 2.5e-4)."""
  if isinstance(v, bool) or v is None:
    return repr(v)
  if isinstance(v, int):
    return f"{v:_}" if abs(v) >= 10_000 else str(v)
  if isinstance(v, float):
    if v.is_integer() and abs(v) >= 10_000:
      return f"{int(v):_}.0"
    if v and abs(v) < 1e-3:
      mantissa, exp = f"{v:.6e}".split("e")
      return f"{mantissa.rstrip('0').rstrip('.')}e{int(exp)}"
    return repr(v)
  if isinstance(v, str):
    return f'"{v}"'
  return repr(v)


def per_env_text(per_env: dict, default: Any, env_names: Sequence[str]) -> str:
  """The per-env defaults of one setting, family by family, e.g. "`brax/*`: `0.001`;
  `brax/ant`, `brax/hopper`: `3e-4`". Where every env of a family has one, the
  value most of them share stands for the family (when it is not `default`) and
  the others follow; else the values other than `default`, grouped."""
  parts = []
  for family in catalog.FAMILIES:
    members = [n for n in env_names if n.startswith(family + "/")]
    groups: dict[str, list] = {}
    for name in members:
      if name in per_env:
        groups.setdefault(value(per_env[name]), []).append(name)
    base = value(default)
    if groups and sum(map(len, groups.values())) == len(members):
      common = max(groups, key=lambda v: len(groups[v]))   # ties: the first env's
      if common != base:
        parts.append(f"`{family}/*`: `{common}`")
      base = common
    parts += [", ".join(f"`{n}`" for n in names) + f": `{v}`"
              for v, names in groups.items() if v != base]
  return "; ".join(parts)


def _cell(text: str) -> str:
  """Text for a markdown table cell: pipes outside code spans escaped."""
  pieces = text.split("`")
  return "`".join(p.replace("|", "\\|") if i % 2 == 0 else p
                  for i, p in enumerate(pieces))


def _summary(spec: Any) -> str:
  """The first paragraph of the learner module's docstring, on one line."""
  doc = inspect.getdoc(sys.modules[spec.config_cls.__module__]) or ""
  return " ".join(doc.split("\n\n", 1)[0].split())


def _section(spec: Any, env_names: Sequence[str]) -> str:
  """A learner's table and its env arguments, without the heading."""
  lines = [f"{_summary(spec)} (`{spec.config_cls.__module__}`)", "",
           "| setting | kind | type | default | per-env defaults | meaning |",
           "|---|---|---|---|---|---|"]
  for s in settings(spec, env_names):
    cells = (f"`{s.name}`", s.kind, f"`{s.type}`", f"`{_cell(value(s.default))}`",
             _cell(per_env_text(s.per_env, s.default, env_names)), _cell(s.meaning))
    lines.append("| " + " | ".join(cells) + " |")
  made = {name: spec.env_defaults(name) for name in env_names}
  made = {name: kw for name, kw in made.items() if kw}
  if made:
    args = "; ".join(f"`{name}` with " + ", ".join(f"`{k}={value(v)}`"
                                                   for k, v in kw.items())
                     for name, kw in made.items())
    lines += ["", f"The tuned settings train these envs with `envs.make` arguments of "
              f"their own (under your `env_kwargs`): {args}."]
  return "\n".join(lines)


def settings_markdown(env_names: Optional[Sequence[str]] = None) -> str:
  """The whole page: every learner of `ALGORITHMS`, in its order; learners that
  share their settings (q_learning and sarsa) share a section."""
  from jaxrl.algorithms import ALGORITHMS   # jax and every learner
  env_names = catalog.names() if env_names is None else list(env_names)
  sections: list[tuple[list, str]] = []
  for name, spec in ALGORITHMS.items():
    body = _section(spec, env_names)
    if sections and sections[-1][1] == body:
      sections[-1][0].append(name)
    else:
      sections.append(([name], body))
  out = [_INTRO]
  for names, body in sections:
    out += [f"## {' and '.join(f'`{n}`' for n in names)}", "", body, ""]
  return "\n".join(out)


def main(argv: Optional[Sequence[str]] = None) -> int:
  p = argparse.ArgumentParser(prog="python -m jaxrl.settings_doc",
                              description="The settings reference page "
                              "(docs/reference/settings.md), from the learners.")
  p.add_argument("--write", action="store_true",
                 help=f"write it to {os.path.relpath(PAGE)} (else print it)")
  args = p.parse_args(argv)
  text = settings_markdown()
  if not args.write:
    sys.stdout.write(text)
    return 0
  os.makedirs(os.path.dirname(PAGE), exist_ok=True)
  with open(PAGE, "w", encoding="utf-8") as f:
    f.write(text)
  print(f"wrote {PAGE}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
