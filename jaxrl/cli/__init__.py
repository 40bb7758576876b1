"""The `jaxrl` command line: solve, train, sweep, eval, envs."""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from typing import Optional, Sequence

from jaxrl.cli import runs, solve


class CLIError(Exception):
  """A user error, printed as one line with a non-zero exit."""


class _HelpFormatter(argparse.HelpFormatter):
  """Wraps help at spaces only: names such as MountainCar-v0 stay whole."""

  def _split_lines(self, text: str, width: int) -> list[str]:
    return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def build_parser() -> argparse.ArgumentParser:
  """The `jaxrl` parser and its subcommands (built without importing JAX)."""
  parser = argparse.ArgumentParser(prog="jaxrl", description=__doc__,
                                   formatter_class=_HelpFormatter)
  parser.add_argument("--cpu-devices", default="auto", metavar="N",
                      help="split the host CPU into N XLA devices, which sweeps shard "
                      "over (XLA:CPU runs one program on about one core); default "
                      f"auto = one per core, at most {MAX_AUTO_CPU_DEVICES}. No effect "
                      "on GPU/TPU runs")
  sub = parser.add_subparsers(dest="command")
  solve.add_parser(sub)
  runs.add_parsers(sub)
  for command in sub.choices.values():
    command.formatter_class = _HelpFormatter
  return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
  parser = build_parser()
  argv = list(sys.argv[1:] if argv is None else argv)
  args, extra = parser.parse_known_args(argv)
  if args.command is None:
    parser.print_help()
    return 2
  args.argv = argv   # the command line as given, for the resume hint of a Ctrl-C
  try:
    _cpu_devices(args.cpu_devices, apply=getattr(args, "uses_jax", True))
    return args.run(args, extra)
  except (ValueError, TypeError, KeyError, CLIError) as e:
    msg = e.args[0] if isinstance(e, KeyError) and e.args else e
    print(f"jaxrl {args.command}: error: {msg}", file=sys.stderr)
    return 2
  except OSError as e:  # a file or folder the user named: one line, not a traceback
    where = f" {e.filename!r}" if e.filename else ""
    print(f"jaxrl {args.command}: error:{where} {e.strerror or e}", file=sys.stderr)
    return 2
  except runs.Interrupted as e:   # Ctrl-C in a run: where it stopped, how to resume
    print(f"jaxrl {args.command}: {e}", file=sys.stderr)
    return INTERRUPTED
  except KeyboardInterrupt:
    print(f"jaxrl {args.command}: interrupted", file=sys.stderr)
    return INTERRUPTED


# The exit status of a process that SIGINT ended (128 + 2), as shells report it.
INTERRUPTED = 130
MAX_AUTO_CPU_DEVICES = 8


def _cpu_devices(text: str, apply: bool = True) -> None:
  """Checks --cpu-devices and, if `apply` (a command that runs JAX), sets it."""
  auto = text == "auto"
  if auto and "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
    return  # the user's own split
  if auto:
    n = min(len(os.sched_getaffinity(0)), MAX_AUTO_CPU_DEVICES)
  else:
    try:
      n = int(text)
    except ValueError:
      raise CLIError(f"--cpu-devices must be 'auto' or a number, got {text!r}") from None
    if n < 1:
      raise CLIError(f"--cpu-devices must be >= 1, got {n}")
  if not apply:
    return
  import jax
  try:
    jax.config.update("jax_num_cpu_devices", n)
  except RuntimeError as e:  # JAX already started in this process
    if not auto and len(jax.devices("cpu")) != n:
      raise CLIError(f"--cpu-devices {n}: JAX is already running with "
                     f"{len(jax.devices('cpu'))} CPU device(s) ({e})") from None


if __name__ == "__main__":
  sys.exit(main())
