"""The main job (``make run``): train MAAC briefly, run DDSA, tune CPFA briefly, compare all three.

    python -m maac_sb3.quickstart [--env ForagingSemiClustered-v0] [--maac-steps 40000] [--folder demo-logs]

Each step is one of the documented CLIs, printed before it runs, so the commands can be copied:

1. ``maac_sb3.train --algo maac`` with the paper's hyperparameters (maac_sb3/hyperparams/maac.yml) for a short
   budget (40,000 transitions by default, a couple of minutes on 2 cores; the paper trains 3,500,000);
2. ``maac_sb3.train --algo ddsa`` (nothing to learn: it saves the spiral controller);
3. ``maac_sb3.train --algo cpfa``: the full default genetic search (50 individuals x 20 generations x 8
   episodes, about 2.5 minutes);
4. ``maac_sb3.evaluate --compare maac ddsa cpfa``: the same seeded 1000-step episodes for all three, the
   table of collected resources at every 100 steps (mean ± 95 % CI), each against the physical ceiling, and
   the collisions.

With so short a budget MAAC is far from the paper's: the point is the pipeline, and the numbers printed are
what this budget gives. benchmarks/paper/ holds the paper-scale runs.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import time


PROGRESS = re.compile(r"\|\s+(fps|total_timesteps)\s+\|\s+(\d+)")


def step(title: str, args: list[str], budget: int | None = None) -> str:
    """Run one CLI, showing its progress as it goes: one line per SB3 log table (transitions so far, of the budget,
    and their rate), the validations and the GA's generations; returns its whole output."""
    command = ["python", "-m", *args]
    print(f"\n== {title}\n$ {shlex.join(command)}", flush=True)
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines, fps, shown = [], None, None
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
        m = PROGRESS.search(line)
        if m and m.group(1) == "fps":
            fps = int(m.group(2))
        elif m and int(m.group(2)) != shown:  # SB3 may log the same step more than once
            shown = int(m.group(2))
            of = f" of {budget:,}" if budget else ""
            rate = f" ({fps:,}/s)" if fps else ""
            print(f"  {shown:,}{of} transitions{rate}, {time.perf_counter() - t:.0f} s", flush=True)
        elif line.startswith(("Validation at", "CPFA GA")):
            print("  " + line.strip(), flush=True)
    proc.wait()
    out = "\n".join(lines)
    if proc.returncode != 0:
        print(out[-4000:])
        raise SystemExit(f"maac_sb3.quickstart: `{shlex.join(command)}` failed with exit code {proc.returncode}")
    tail = [line for line in lines if line.startswith(("Saving to", "wrote", "Log path"))]
    print("\n".join(tail[-2:]) + f"\n({time.perf_counter() - t:.0f} s)", flush=True)
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m maac_sb3.quickstart", description=__doc__.split("\n")[0])
    p.add_argument("--env", default="ForagingSemiClustered-v0")
    p.add_argument("--folder", default="demo-logs", help="log folder (rl_zoo3 layout)")
    p.add_argument("--maac-steps", type=int, default=40_000, help="MAAC's training transitions")
    p.add_argument("--cpfa-steps", type=int, default=None,
                   help="CPFA's GA budget (8,000 steps a trial; default: the YAML's full GA, 8,000,000)")
    p.add_argument("--episodes", type=int, default=10, help="seeded evaluation episodes")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    common = ["--env", args.env, "-f", args.folder, "--seed", str(args.seed), "-tb", f"{args.folder}/tb"]
    step("MAAC, paper hyperparameters, short budget",
         ["maac_sb3.train", "--algo", "maac", *common, "-n", str(args.maac_steps), "--eval-freq", "-1"],
         budget=args.maac_steps)
    step("DDSA (no parameters)", ["maac_sb3.train", "--algo", "ddsa", *common, "-n", "1000", "--eval-freq", "-1"])
    budget = [] if args.cpfa_steps is None else ["-n", str(args.cpfa_steps)]
    step("CPFA, tuned by the genetic search", ["maac_sb3.train", "--algo", "cpfa", *common, *budget,
                                              "--eval-freq", "-1"])
    out = step("MAAC beside DDSA and CPFA on the same seeded 1000-step episodes",
               ["maac_sb3.evaluate", "--compare", "maac", "ddsa", "cpfa", "-f", args.folder, "--env", args.env,
                "--episodes", str(args.episodes), "--no-progress"])
    print("\n" + out.split("\nwrote")[0].strip())


if __name__ == "__main__":
    main()
