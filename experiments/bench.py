"""Benchmarks: ``python -m experiments.bench --suite {env,networks,train,catch,compile}``.

Each suite lives in ``experiments/benchmarks/<suite>.py`` and exposes
``add_arguments(parser)`` and ``run(args) -> dict``. Every result carries the
device it was measured on; ``--json OUT`` also writes it to disk.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from experiments.common import device_info, write_json_atomic

SUITES = ("env", "networks", "train", "catch", "compile")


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
  except ValueError as e:  # the suites' own checks of their arguments (an unknown config, shape or arch, a bad size)
    print(f"error: {e}", file=sys.stderr)
    return 2
  result = {"suite": args.suite, "device": device_info(), **result}
  print(json.dumps(result, indent=2, default=str))
  if args.json:
    write_json_atomic(args.json, result)
  return 0


if __name__ == "__main__":
  sys.exit(main())
