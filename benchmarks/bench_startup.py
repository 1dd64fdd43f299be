"""Start-up of the command line, against issue 16's targets (once installed, caches built).

    python benchmarks/bench_startup.py [--repeats 7] [--json OUT]

Each figure is the wall-clock time of a fresh process (median and minimum of ``--repeats``):

* ``python -c "import goalgrasp"`` (target: at most 1.5 s);
* ``goalgrasp generate --help``;
* the start-up of the README's first command, ``goalgrasp generate --object mug --out DIR``:
  from launching the process until generation begins, i.e. the interpreter, the imports,
  parsing the arguments, building the object and loading the body model and both networks
  (target: at most 2 s). The child runs the real ``goalgrasp.cli.main`` with the
  pipeline's model loader wrapped: when the loaded models are returned, it writes the time
  since its parent launched it and exits, so neither generation nor the exports run;
* for scale, ``python -c "import torch"`` (a floor no start-up can go below).

The first run after installing also builds the caches (the Anny pack, the built-in objects):
run ``goalgrasp setup`` first, as the README does. Prints the machine's load average: the
figures are wall-clock, so a busy machine slows them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Issue 16's targets, seconds.
TARGET_IMPORT_S, TARGET_STARTUP_S = 1.5, 2.0

_STARTUP_CHILD = """
import sys, time
launched = float(sys.argv[1])
import goalgrasp.pipeline as pipeline
from goalgrasp import cli

load_models = pipeline._models


def loaded_then_stop(*args, **kwargs):
    load_models(*args, **kwargs)
    sys.stdout.write(f"{time.time() - launched:.6f}\\n")
    sys.stdout.flush()
    raise SystemExit(0)


pipeline._models = loaded_then_stop
cli.main(["generate", "--object", "mug", "--out", sys.argv[2], "--quiet"])
raise SystemExit("generation was never reached")
"""


def _wall(command: list[str]) -> float:
    """Seconds a fresh process running ``command`` takes, start to exit."""
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def _startup(out: str) -> float:
    """Seconds from launching the first command until its models are loaded."""
    launched = time.time()
    done = subprocess.run([sys.executable, "-c", _STARTUP_CHILD, repr(launched), out],
                          check=True, capture_output=True, text=True)
    return float(done.stdout.strip().splitlines()[-1])


def _summary(values: list[float]) -> dict[str, float | list[float]]:
    return {"median_s": statistics.median(values), "min_s": min(values), "runs_s": values}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", type=Path, default=None, help="write every figure here")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    cli = shutil.which("goalgrasp") or parser.error("the goalgrasp command is not on PATH; "
                                                    "activate the environment first")
    python = sys.executable
    out = tempfile.mkdtemp(prefix="goalgrasp-startup-")
    cases = {
        "import torch": lambda: _wall([python, "-c", "import torch"]),
        "import goalgrasp": lambda: _wall([python, "-c", "import goalgrasp"]),
        "goalgrasp generate --help": lambda: _wall([cli, "generate", "--help"]),
        "generate start-up (until the models are loaded)": lambda: _startup(out),
    }
    _startup(out)  # builds any missing cache once, outside the timings
    results = {name: _summary([run() for _ in range(args.repeats)])
               for name, run in cases.items()}
    shutil.rmtree(out, ignore_errors=True)

    load = os.getloadavg()
    print(f"{os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, "
          f"{args.repeats} runs each\n")
    print("| what | median | min |\n| --- | --- | --- |")
    for name, r in results.items():
        print(f"| {name} | {r['median_s']:.2f} s | {r['min_s']:.2f} s |")
    imp = results["import goalgrasp"]["median_s"]
    start = results["generate start-up (until the models are loaded)"]["median_s"]
    print(f"\nimport goalgrasp: {imp:.2f} s (target <= {TARGET_IMPORT_S} s: "
          f"{'met' if imp <= TARGET_IMPORT_S else 'missed'}); first command's start-up: "
          f"{start:.2f} s (target <= {TARGET_STARTUP_S} s: "
          f"{'met' if start <= TARGET_STARTUP_S else 'missed'})")
    if args.json is not None:
        args.json.write_text(json.dumps({"load_average": load, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
