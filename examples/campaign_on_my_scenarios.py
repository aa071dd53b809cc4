"""A campaign on your own scenarios (docs/USAGE.md, 3), two ways:

1. your own scenario *distribution*: a configuration file (``my_scenarios.yaml``: eight boulders
   instead of six, placed closer) and ``marsnav verify --config`` on it: seeded scenarios of that
   distribution, every row with Wilson and Clopper-Pearson bounds, the oracle, a Markdown table
   (the baselines: a learned policy runs only under the env rules it was trained with);
2. your own scenario *list*: a JSON file of scenarios (``Scenario.to_dict``: rover, target,
   boulders in metres), checked against the rules, run with :func:`marsnav.compose.rollout`.

    python examples/campaign_on_my_scenarios.py [--out DIR] [--episodes N]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from marsnav import resources
from marsnav.cli import main as marsnav
from marsnav.compose import rollout
from marsnav.env import Event, Scenario, ScenarioBatch
from marsnav.policy import load_policy
from marsnav.system.io import resolve_config
from marsnav.verification.stats import wilson_interval

MY_DISTRIBUTION = """\
# eight boulders, at least 5.5 m apart (the defaults: six, 6.8 m); every other setting the default
env:
  num_boulders: 8
  min_boulder_separation_m: 5.5
"""

MY_SCENARIOS = [  # the rules' placement conditions hold (everything at least 6.8 m apart)
    {"rover": [3.0, 3.0], "target": [21.0, 21.0], "boulders": [[9.0, 9.0], [13.0, 15.5], [16.0, 8.0]]},
    {"rover": [3.0, 21.0], "target": [21.0, 4.0], "boulders": [[12.0, 12.5], [5.0, 12.0], [19.0, 13.0]]},
    {"rover": [2.5, 12.5], "target": [22.0, 12.5], "boulders": [[10.0, 12.5], [16.0, 8.5], [16.0, 16.5]]},
]


def run_distribution(out: Path, episodes: int, seed: int = 7) -> dict:
    config = out / "my_scenarios.yaml"
    config.write_text(MY_DISTRIBUTION)
    campaign = out / "campaign"
    # Baselines only: a learned policy runs only under the env rules it was trained with (verify
    # refuses it here, naming --config); train one on this file with `marsnav train --config`.
    code = marsnav(["verify", "--config", str(config), "--policies", "straight_line", "tangent",
                    "--fidelity", "F1", "--filter", "on", "--episodes", str(episodes), "--seed", str(seed),
                    "--out", str(campaign), "--no-plots", "--no-progress"])
    if code != 0:
        raise SystemExit(f"marsnav verify exited with {code}")
    print((campaign / "table.md").read_text())
    return json.loads((campaign / "summary.json").read_text())


def run_list(out: Path) -> dict[str, object]:
    path = out / "my_scenarios.json"
    path.write_text(json.dumps(MY_SCENARIOS, indent=1))
    policy = load_policy(resources.shipped_policy(resources.DEPLOYED_POLICY))
    config = resolve_config(None, policy.config)
    scenarios = [Scenario.from_dict(d) for d in json.loads(path.read_text())]
    for i, scenario in enumerate(scenarios):  # the rules' placement conditions (clear start, target)
        if scenario.violations(config.env):
            raise SystemExit(f"{path} scenario {i}: {'; '.join(scenario.violations(config.env))}")
    batch = rollout("F1", policy, ScenarioBatch.stack(scenarios), config)
    reached = int(np.sum(batch.event == Event.REACHED_TARGET))
    low, high = wilson_interval(reached, len(scenarios))
    return {"events": [Event(int(e)).label for e in batch.event], "reached": reached,
            "wilson95": [low, high], "min_clearance_m": float(np.min(batch.min_clearance_m))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("my_campaign"))
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    run_distribution(args.out, args.episodes)
    print(json.dumps(run_list(args.out), indent=1))


if __name__ == "__main__":
    main()
