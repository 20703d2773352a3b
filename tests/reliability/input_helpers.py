"""What the input tests share (test_inputs.py, test_fuzz.py): a YAML alias bomb, and `vsdrake run`'s option
handling up to the point where it would simulate."""

from vsdrake import cli
from vsdrake.scenarios.registry import get_scenario

#: A "billion laughs": 9^6 = 531 441 leaves from 6 short lines.
BOMB = "\n".join(
    [f"a0: &a0 [{', '.join(['x'] * 9)}]"] + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 6)]
)


def run_options(argv):
    """``vsdrake run``'s validated config for ``argv`` (what it configures before anything runs)."""
    args = cli.build_parser().parse_args(["run", *argv])
    options = cli.scenario_options(args)
    return get_scenario(args.name).configure(options)
