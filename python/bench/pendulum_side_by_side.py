"""Pendulum-v1 to a held-out mean return of -200: knotfly's `train pendulum` against
Stable-Baselines3 (RL-Zoo settings, ``sb3_pendulum.py`` beside this file), one run after the
other, and the markdown table of docs/recorded/pendulum-time-to-threshold.md. Not a CI test.

    python python/bench/pendulum_side_by_side.py --sb3-python SB3_VENV/bin/python [--seeds 1 2 3]

Run it from the repository root after ``cargo build --release --workspace``, with nothing else
running. SB3_VENV is a scratch virtual environment outside the repository (``python -m venv sb3
&& sb3/bin/pip install torch stable-baselines3 gymnasium``).

knotfly's time is the ``training_seconds`` of the first row of ``evaluations.csv`` at or above
-200 (rollouts and updates; each held-out evaluation, 100 deterministic episodes, excluded),
with ``[evaluation] every_steps = 4096`` and every other setting `train pendulum`'s default. Its
final return is ``eval pendulum --episodes 100`` on the best checkpoint, the one `train` hands on.
Stable-Baselines3's is the first rollout-start snapshot at or above -200 (``sb3_pendulum.py``).
"""
import argparse
import csv
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BENCH = Path(__file__).resolve().parent


def sb3(python, seed, steps):
    out = subprocess.run([python, str(BENCH / "sb3_pendulum.py"), str(seed), str(steps)],
                         check=True, capture_output=True, text=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    first = result["first_at_or_above_-200"]
    return {"steps": first and first["steps"], "seconds": first and first["train_s"],
            "final": result["final_100"][0], "sps": result["sps"]}


def knotfly(train, evaluate, seed, scratch):
    config = scratch / "every4096.toml"
    config.write_text("[evaluation]\nevery_steps = 4096\n")
    out = scratch / f"seed{seed}"
    done = subprocess.run([train, "pendulum", "--seed", str(seed), "--config", str(config),
                           "--out", str(out)], check=True, capture_output=True, text=True)
    first = None
    with open(out / "evaluations.csv") as f:
        for row in csv.DictReader(f):
            if float(row["score"]) >= -200:
                first = (int(row["steps"]), float(row["training_seconds"]))
                break
    report = subprocess.run([evaluate, "pendulum", "--checkpoint",
                             str(out / "checkpoints" / "best"), "--episodes", "100"],
                            check=True, capture_output=True, text=True).stdout
    final = next(float(line.split()[2]) for line in report.splitlines()
                 if line.strip().startswith("mean return"))
    summary = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""
    return {"steps": first and first[0], "seconds": first and first[1], "final": final,
            "summary": summary}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sb3-python", required=True,
                        help="the Python of a virtual environment with stable-baselines3")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--sb3-steps", type=int, default=100_000)
    parser.add_argument("--train", default="target/release/train")
    parser.add_argument("--eval", default="target/release/eval")
    args = parser.parse_args()
    rows, ratios = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            theirs = sb3(args.sb3_python, seed, args.sb3_steps)
            ours = knotfly(args.train, args.eval, seed, Path(tmp))
            ratio = (theirs["seconds"] / ours["seconds"]
                     if theirs["seconds"] and ours["seconds"] else None)
            if ratio:
                ratios.append(ratio)
            rows.append((seed, theirs, ours, ratio))
            print(f"seed {seed}: SB3 {theirs}, knotfly {ours}", file=sys.stderr)
    fmt = lambda r: f"{r['steps']:,}, {r['seconds']:.2f} s" if r["steps"] else "not reached"
    print("| seed | SB3: steps, seconds to −200 | knotfly: steps, seconds | ratio "
          "| final, 100 episodes: SB3 / knotfly |")
    print("|---|---|---|---|---|")
    for seed, theirs, ours, ratio in rows:
        shown = f"**{ratio:.2f}×**" if ratio else "—"
        print(f"| {seed} | {fmt(theirs)} | {fmt(ours)} | {shown} "
              f"| {theirs['final']:.1f} / {ours['final']:.1f} |")
    if ratios:
        print(f"\nMedian ratio **{statistics.median(ratios):.2f}×**, least {min(ratios):.2f}×; "
              f"SB3 {min(r[1]['sps'] for r in rows):,.0f}–{max(r[1]['sps'] for r in rows):,.0f} "
              "steps/s over its whole runs.")


if __name__ == "__main__":
    main()
