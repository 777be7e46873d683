"""Benchmarks: ``python -m experiments.bench --suite {env,physics,networks,train,catch,compile}``.

Each suite lives in ``experiments/benchmarks/<suite>.py`` and exposes
``add_arguments(parser)`` and ``run(args) -> dict``. Every result carries the
device it was measured on; ``--json OUT`` also writes it to disk.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import traceback

from experiments.common import device_info, write_json_atomic

SUITES = ("env", "physics", "networks", "train", "catch", "compile")


_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _raised_here(error: BaseException) -> bool:
  """Whether ``error`` was raised by this repository's code (an input check) rather than by a dependency."""
  frames = traceback.extract_tb(error.__traceback__)
  where = os.path.abspath(frames[-1].filename) if frames else ""
  return where.startswith(_ROOT + os.sep) and f"{os.sep}site-packages{os.sep}" not in where


def main(argv: list[str] | None = None) -> int:
  argv = sys.argv[1:] if argv is None else argv
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                   epilog="--suite NAME --help lists that suite's options")
  parser.add_argument("--suite", choices=SUITES, required=True)
  parser.add_argument("--json", default=None, help="write the results here")
  pre = argparse.ArgumentParser(add_help=False)
  pre.add_argument("--suite", choices=SUITES)
  known, _ = pre.parse_known_args(argv)
  if known.suite is None:  # --help (or a missing --suite) before the suite's options are known
    parser.parse_args(argv)
  module = importlib.import_module(f"experiments.benchmarks.{known.suite}")
  module.add_arguments(parser)
  args = parser.parse_args(argv)

  try:
    result = module.run(args)
  except ValueError as e:
    if not _raised_here(e):  # JAX's or MuJoCo's own: keep the traceback
      raise
    print(f"error: {e}", file=sys.stderr)  # the suites' and the library's checks of their input
    return 2
  result = {"suite": args.suite, "device": device_info(), **result}
  print(json.dumps(result, indent=2, default=str))
  if args.json:
    write_json_atomic(args.json, result)
  return 0


if __name__ == "__main__":
  sys.exit(main())
