"""The `jaxrl` command line."""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from jaxrl.cli import solve


class CLIError(Exception):
  """A user error, printed as one line with a non-zero exit."""


def main(argv: Optional[Sequence[str]] = None) -> int:
  parser = argparse.ArgumentParser(prog="jaxrl", description=__doc__)
  sub = parser.add_subparsers(dest="command")
  solve.add_parser(sub)
  argv = list(sys.argv[1:] if argv is None else argv)
  args, extra = parser.parse_known_args(argv)
  if args.command is None:
    parser.print_help()
    return 2
  try:
    return args.run(args, extra)
  except (ValueError, TypeError, KeyError) as e:
    msg = e.args[0] if isinstance(e, KeyError) and e.args else e
    print(f"jaxrl {args.command}: error: {msg}", file=sys.stderr)
    return 2


if __name__ == "__main__":
  sys.exit(main())
