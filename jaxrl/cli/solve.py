"""`jaxrl solve`: solve a tabular MDP exactly and show values and policy."""

from __future__ import annotations

import argparse
import ast
import inspect
import os
from typing import Optional

import envs  # its names load on first use: no JAX for --help
from envs import catalog

METHODS = {"vi": "value iteration", "qvi": "Q-value iteration",
           "pi": "policy iteration", "fh": "finite-horizon backward induction"}


def add_parser(sub) -> None:
  p = sub.add_parser(
      "solve", help="solve a tabular MDP exactly (VI, QVI, PI, finite horizon)",
      description="Solve a tabular MDP exactly. Generator parameters go as "
      "--NAME VALUE or --param NAME=VALUE (e.g. --map_name 8x8 --slippery false). "
      "With no arguments: the lecture's inventory problem over horizon N = 3.")
  p.add_argument("--env", default="inventory",
                 help=f"one of {', '.join(catalog.TABULAR)} "
                 "(a 'tabular/' prefix is accepted)")
  p.add_argument("--method", default=None, choices=sorted(METHODS),
                 help="default: fh for inventory, vi otherwise")
  p.add_argument("--gamma", type=float, default=None, help="override the discount")
  p.add_argument("--horizon", type=int, default=3, help="N for --method fh")
  p.add_argument("--tol", type=float, default=1e-6,
                 help="vi, qvi: stop once the Bellman residual is below this")
  p.add_argument("--max-iters", type=int, default=10_000,
                 help="vi, qvi, pi: the most iterations")
  p.add_argument("--seed", type=int, default=None,
                 help="PRNG seed of a garnet draw (default: the one envs.make uses)")
  p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                 help="a generator parameter, e.g. --param map_name=8x8 (the same as "
                 "--map_name 8x8)")
  p.add_argument("--out", default=os.path.join("jaxrl_out", "solve"),
                 help="folder for the PNG")
  p.set_defaults(run=run)


def _parse_value(text: str):
  low = text.lower()
  if low in ("true", "false"):
    return low == "true"
  if low == "none":
    return None
  try:
    return ast.literal_eval(text)
  except (ValueError, SyntaxError):
    return text


def parse_params(extra: list[str], pairs: list[str]) -> dict:
  """Raw generator kwargs from leftover '--name value' words and '--param k=v' pairs."""
  params = {}
  for pair in pairs:
    if "=" not in pair:
      raise ValueError(f"--param expects NAME=VALUE, got {pair!r}")
    k, v = pair.split("=", 1)
    params[k.strip().replace("-", "_")] = v
  i = 0
  while i < len(extra):
    word = extra[i]
    if not word.startswith("--") or word == "--":
      raise ValueError(f"unexpected argument {word!r}")
    key, _, val = word[2:].partition("=")
    if not val:
      if i + 1 >= len(extra) or extra[i + 1].startswith("--"):
        raise ValueError(f"parameter --{key} needs a value")
      val, i = extra[i + 1], i + 1
    params[key.replace("-", "_")] = val
    i += 1
  return params


def build_mdp(name: str, params: dict, seed: Optional[int]) -> envs.TabularMDP:
  """The MDP of generator `name` (garnet: drawn from PRNGKey(seed), None for
  envs.tabular.GARNET_SEED)."""
  import jax
  from envs import checks
  name = name.removeprefix("tabular/")
  checks.one_of(name, "env", envs.tabular.GENERATORS)
  fn = envs.tabular.GENERATORS[name]
  signature = inspect.signature(fn).parameters
  accepted = [p for p in signature if p != "key"]
  for key in params:
    if key not in accepted:
      raise ValueError(f"unknown parameter {key!r} for env {name!r}"
                       f"{checks.suggest(key, accepted)}")
  # Text stays text where the parameter's default is text (e.g. layout "3.5").
  typed = {k: v if isinstance(signature[k].default, str) else _parse_value(v)
           for k, v in params.items()}
  checks.like_defaults(fn, typed, f"env {name}")  # --slippery no is not True
  kwargs = {**envs.tabular.DEFAULTS.get(name, {}), **typed}
  if name == "garnet":
    if kwargs.get("num_mdps") is not None:
      raise ValueError("jaxrl solve shows one MDP; leave num_mdps unset")
    seed = envs.tabular.GARNET_SEED if seed is None else seed
    return fn(jax.random.PRNGKey(seed), **kwargs)
  return fn(**kwargs)


def _check_flags(args: argparse.Namespace) -> None:
  """The numbers of the command line, named as flags, before any MDP is built."""
  from envs import checks
  checks.positive_float(args.tol, "--tol")
  checks.loop_count(args.max_iters, "--max-iters")
  checks.loop_count(args.horizon, "--horizon")


def run(args: argparse.Namespace, extra: list[str]) -> int:
  import jaxrl
  from jaxrl.planning import render
  from jaxrl.planning.finite_horizon import check_horizon
  _check_flags(args)
  mdp = build_mdp(args.env, parse_params(extra, args.param), args.seed)
  if args.gamma is not None:
    mdp = mdp.with_gamma(args.gamma)
  method = args.method or ("fh" if mdp.meta.name == "inventory" else "vi")
  if method == "fh":
    check_horizon(mdp, args.horizon, name="--horizon")   # its tables fit memory
    res = jaxrl.finite_horizon(mdp, args.horizon)
  elif method == "pi":
    res = jaxrl.policy_iteration(mdp, max_iters=args.max_iters)
  else:
    solver = jaxrl.value_iteration if method == "vi" else jaxrl.q_value_iteration
    res = solver(mdp, tol=args.tol, max_iters=args.max_iters)
  gamma = float(mdp.gamma)
  head = f"{mdp.meta.name}: {METHODS[method]}, gamma = {gamma:g}"
  if method == "fh":
    head += f", horizon N = {args.horizon}"
  else:
    head += (f", {int(res.iterations)} iterations, residual {float(res.residual):.2e}"
             f"{'' if bool(res.converged) else ' (NOT converged)'}")
  if mdp.meta.cost:
    head += "  (cost problem: J = -V)"
  print(head)
  print(render.text_table(mdp, res, finite=method == "fh"))
  path = os.path.join(args.out, f"{mdp.meta.name}_{method}.png")
  render.save_figure(mdp, res, method == "fh", path,
                     title=head.split("  (")[0].replace(", ", "\n", 1))
  print(f"\nwrote {path}")
  return 0
