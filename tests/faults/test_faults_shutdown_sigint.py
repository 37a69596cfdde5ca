"""Fault: SIGINT to a node of the running lockstep loop (issue 11 item 7).

The four processes of launch_rig's lockstep graph are started as a shell script's `node &`
starts them (SIGINT inherited as ignored) and normally; once samples flow, one of them gets
SIGINT at a random moment (a random number of further /clock messages), then the others in
the launcher's stop order. Every process must exit 0 with no traceback. One trial per node
and start mode here; bench/bench_sigint.py runs >= 10 per node and mode for the figure.
"""

from __future__ import annotations

import os
import random

import pytest
from faults.shutdown_trials import GRAPH, run_trial

pytestmark = pytest.mark.node


@pytest.mark.parametrize("ignore_sigint", [True, False], ids=["shell-background", "normal"])
@pytest.mark.parametrize("target", GRAPH)
def test_faults_shutdown_sigint_while_samples_flow(probe, tmp_path, target, ignore_sigint):
    seed = random.randrange(1 << 30)
    trial = run_trial(probe, int(os.environ["ROS_DOMAIN_ID"]), tmp_path, target, ignore_sigint, random.Random(seed))
    print(f"seed {seed}: {trial.describe()}")
    bad = {n: o for n, o in trial.outcomes.items() if not o.clean}
    assert not bad, f"seed {seed}: {trial.describe()}\n" + "\n".join(
        f"----- {n} -----\n{o.log.read_text(errors='replace')[-3000:]}" for n, o in bad.items())
    assert set(trial.outcomes) == set(GRAPH)
