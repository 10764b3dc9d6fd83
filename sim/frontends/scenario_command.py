"""``emrac-sim scenario``: a scenario as it resolves, from the one schema."""

from __future__ import annotations

from sim.experiment.scenario import load_scenario
from sim.experiment.scenario_text import differences, key_reference, resolved_text, toml_value
from tracks import InputError

from .exits import EXIT_OK


def cmd_scenario(args) -> int:
    if args.keys:
        if args.scenario or args.show or args.set:
            raise InputError("--keys", "prints the reference of every key; give it alone")
        print(key_reference(), end="")
        return EXIT_OK
    sc = load_scenario(args.scenario, args.set)
    if args.show:
        print(resolved_text(sc), end="")
        return EXIT_OK
    changed = differences(sc)
    print(f"{sc.name}: {sc.settings.description or '(no description)'}")
    verb = "key differs" if len(changed) == 1 else "keys differ"
    print(f"  from {sc.source}; {len(changed)} {verb} from the defaults (--show prints the "
          "complete file)")
    for key, value, default in changed:
        print(f"  {key} = {toml_value(value)}   (default {toml_value(default)})")
    return EXIT_OK
