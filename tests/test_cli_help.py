"""`jaxrl --help`, each command's --help and `jaxrl envs` import no JAX, every
argument says what it is for, and the choices the help lists (read without JAX)
are the live registries'."""

import argparse
import subprocess
import sys

import pytest

from _scripts import script_env
from jaxrl.cli import build_parser, choices, main

COMMANDS = ["solve", "train", "sweep", "eval", "envs"]


def test_help_and_envs_import_no_jax():
  # A fresh Python: this one has JAX loaded already. Speed itself is measured in
  # benchmarks, not asserted here; what makes --help slow is what it imports.
  script = f"""if True:
    import contextlib, io, sys
    import jaxrl.cli
    from jaxrl.cli import build_parser, main
    build_parser()
    with contextlib.redirect_stdout(io.StringIO()) as out:
      for argv in [[]] + [[c] for c in {COMMANDS!r}]:
        try:
          main(argv + ["--help"])
        except SystemExit as e:
          assert e.code == 0, (argv, e.code)
      assert main(["envs"]) == 0
    assert "brax/inverted_pendulum" in out.getvalue()
    heavy = sorted(m for m in ("jax", "jaxlib", "brax", "gymnax", "flax", "optax",
                               "mujoco", "matplotlib") if m in sys.modules)
    print("HEAVY", heavy)
  """
  proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                        env=script_env(), timeout=120)
  assert proc.returncode == 0, proc.stderr[-3000:]
  assert "HEAVY []" in proc.stdout, proc.stdout[-2000:]


def _parsers():
  parser = build_parser()
  sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
  return parser, sub


def test_every_argument_of_every_command_has_help():
  parser, sub = _parsers()
  assert sorted(sub.choices) == sorted(COMMANDS)
  helps = {a.dest: a.help for a in sub._choices_actions}
  for name, command in [("jaxrl", parser), *sub.choices.items()]:
    assert command.description, f"{name} has no description"
    assert name == "jaxrl" or helps.get(name), f"{name} has no one-line help"
    for action in command._actions:
      if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
        continue
      what = action.option_strings[-1] if action.option_strings else action.dest
      assert action.help and action.help.strip() and action.help != argparse.SUPPRESS, \
          f"jaxrl {name}: {what} has no help"


def test_help_lists_the_choices_and_the_video_formats(capsys):
  with pytest.raises(SystemExit):
    main(["train", "--help"])
  text = " ".join(capsys.readouterr().out.split())
  for algo in choices.ALGORITHMS:
    assert algo in text
  for name in ("tabular/{chain,", "brax/{ant,", "inverted_pendulum", "MountainCar-v0",
               "gymnax/{CartPole-v1,"):
    assert name in text, name
  with pytest.raises(SystemExit):
    main(["eval", "--help"])
  text = " ".join(capsys.readouterr().out.split())
  assert "FILE.mp4 or FILE.gif (any env), or FILE.html (Brax envs only" in text


def test_the_static_lists_are_the_live_registries():
  import envs
  import jaxrl
  from envs import catalog
  assert list(choices.ALGORITHMS) == list(jaxrl.ALGORITHMS)
  assert catalog.names() == envs.names()
  for family in catalog.FAMILIES:
    assert catalog.names(family) == envs.names(family), family
  assert list(catalog.TABULAR) == sorted(envs.tabular.GENERATORS)
  from envs.brax_env import BACKENDS
  from envs.registry import brax_backends
  assert catalog.BACKENDS == BACKENDS and brax_backends is catalog.brax_backends
  with pytest.raises(ValueError, match="unknown env family 'atari'"):
    catalog.names("atari")


def test_the_jaxrl_command_quiets_xla_before_jax_loads():
  script = """if True:
    import os, sys
    os.environ.pop("TF_CPP_MIN_LOG_LEVEL", None)
    sys.argv[0] = "/some/bin/jaxrl"   # as the console script runs
    import jaxrl.cli
    print("LEVEL", os.environ.get("TF_CPP_MIN_LOG_LEVEL"), "jax" in sys.modules)
  """
  proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                        env=script_env(), timeout=60)
  assert "LEVEL 3 False" in proc.stdout, proc.stdout + proc.stderr[-2000:]
