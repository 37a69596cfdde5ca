"""SIGINT trials per node of the running lockstep graph, both start modes (issue 11 figure).

    source scripts/env.sh && python bench/bench_sigint.py [--trials 10] [--seed S]

Each trial starts launch_rig's lockstep graph (recorder, cekf, pid, plant; its own command
lines) as a shell script's ``node &`` does (SIGINT inherited as ignored) or normally, waits
until samples flow, sends SIGINT to one node after a random number of further /clock
messages, then SIGINT to the others in the launcher's stop order (tests/faults/shutdown_trials.py).
Prints, per start mode and node, the trials in which the interrupted node exited 0 with no
traceback, and the same for every process of the trials (goal: 100 %).
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from faults.shutdown_trials import GRAPH, run_trial  # noqa: E402

from heli_msgs_py.background import BackgroundNode  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=10, help="trials per node and start mode")
    ap.add_argument("--seed", type=int, default=None, help="random moments (default: a random seed, printed)")
    a = ap.parse_args()
    seed = a.seed if a.seed is not None else random.randrange(1 << 30)
    rng = random.Random(seed)
    domain = int(os.environ["ROS_DOMAIN_ID"])
    print(f"bench_sigint: {a.trials} trials per node and start mode, seed {seed}, ROS_DOMAIN_ID={domain}", flush=True)
    watch = BackgroundNode("bench_sigint")
    table: dict[tuple[bool, str], list[bool]] = {}
    every: dict[bool, list[bool]] = {True: [], False: []}
    try:
        for ignore in (True, False):
            for target in GRAPH:
                for _ in range(a.trials):
                    with tempfile.TemporaryDirectory(prefix="bench_sigint_") as d:
                        t = run_trial(watch, domain, Path(d), target, ignore, rng)
                        table.setdefault((ignore, target), []).append(t.target_clean)
                        every[ignore] += [o.clean for o in t.outcomes.values()]
                        if not all(o.clean for o in t.outcomes.values()):
                            print("  NOT CLEAN: " + t.describe(), flush=True)
                            for o in t.outcomes.values():
                                if not o.clean:
                                    print("    " + "\n    ".join(o.log.read_text(errors="replace").splitlines()[-15:]), flush=True)
                ok = table[(ignore, target)]
                mode = "SIGINT ignored (shell &)" if ignore else "normal"
                print(f"{mode:26s} SIGINT to {target:9s}: {sum(ok)}/{len(ok)} exited 0, no traceback", flush=True)
    finally:
        watch.close()
    print("\n=== bench_sigint ===")
    for ignore in (True, False):
        mode = "SIGINT ignored (shell &)" if ignore else "normal"
        tgt = [x for (i, _), v in table.items() if i == ignore for x in v]
        print(f"{mode:26s}: interrupted node clean {sum(tgt)}/{len(tgt)} ({100 * sum(tgt) / max(len(tgt), 1):.0f} %); "
              f"every process clean {sum(every[ignore])}/{len(every[ignore])}")
    allok = all(all(v) for v in table.values()) and all(all(v) for v in every.values())
    print(f"goal 100 %: {'MET' if allok else 'NOT MET'}")
    return 0 if allok else 1


if __name__ == "__main__":
    sys.exit(main())
