"""Scenario files: declared once, written as differences, shown complete, older files kept.

The schema is derived from the settings' declarations; a shipped scenario says only what
it changes from its base; ``emrac-sim scenario NAME --show`` prints a complete file that
loads back to the same run; a complete file in the form written before bases and the
renamed tables loads to the same settings with one warning line per renamed table."""

from __future__ import annotations

import dataclasses
import tomllib
import warnings
from pathlib import Path

import pytest

import sim
from sim.experiment.scenario import (
    SCHEMA,
    Field,
    load_scenario,
    scenario_dir,
)
from sim.experiment.scenario_text import defaults, key_reference, resolved_text
from sim.experiment.settings import RENAMED, Settings, settings_fields
from sim.frontends.cli import main
from tracks import InputError

ROOT = Path(__file__).resolve().parents[1]
COMPLETE = Path(__file__).parent / "data" / "gaydon-complete.toml"
SHORT = {"simulation.time_limit": 4.0}


def _trace_hash(scenario, overrides=SHORT) -> str:
    return sim.run(scenario, overrides=overrides).run_result.trace.sha256()


def _leaves(values: dict, prefix: str = ""):
    for key, value in values.items():
        if isinstance(value, dict) and isinstance(SCHEMA_AT(prefix + key), dict):
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield prefix + key, value


def SCHEMA_AT(dotted: str):  # noqa: N802 - reads like the table it returns
    node = SCHEMA
    for part in dotted.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return node


def test_every_key_is_declared_with_a_meaning_and_its_default_is_allowed():
    fields = 0
    for _, spec in _leaves({k: v for k, v in SCHEMA.items()}):
        assert isinstance(spec, Field) and spec.doc, spec
        fields += 1
    assert fields > 60
    # a scenario that sets nothing is the defaults, and they pass their own checks
    sc = load_scenario(str(scenario_dir() / "gaydon.toml"))
    assert {k: v for k, v in sc.values.items() if k not in ("name", "description")} == \
        {k: v for k, v in defaults().items() if k not in ("name", "description")}
    assert dataclasses.replace(sc.settings, name="custom", description="") == Settings()


def test_a_default_lives_in_the_owner_only():
    # the schema's default is the owning dataclass's own (a change there changes both)
    nominal = next(f for f in settings_fields(type(Settings().nominal_model))
                   if f.name == "steer_limit")
    assert SCHEMA["nominal_model"]["steer_limit"].default == nominal.default
    assert SCHEMA["steering"]["delay"].default == Settings().steering.delay == 0.06
    assert SCHEMA["simulation"]["timestep"].default == Settings().scene.timestep


@pytest.mark.parametrize("name", sim.scenarios())
def test_no_shipped_scenario_repeats_a_value_of_its_base(name):
    path = scenario_dir() / f"{name}.toml"
    own = tomllib.loads(path.read_text())
    base = own.pop("base", None)
    reference_values = load_scenario(base).values if base else defaults()
    assert not set(own) & set(RENAMED), "shipped files use today's names"
    repeated = [key for key, value in _leaves(own) if key not in ("name", "description")
                and _get(reference_values, key) == value]
    assert repeated == [], f"{name} repeats its base's {repeated}"


def _get(values: dict, dotted: str):
    node = values
    for part in dotted.split("."):
        node = node[part]
    return node


@pytest.mark.parametrize("name", sim.scenarios())
def test_the_shown_file_loads_back_to_the_same_settings(tmp_path, name):
    sc = load_scenario(name)
    shown = tmp_path / f"{name}.toml"
    shown.write_text(resolved_text(sc))
    again = load_scenario(str(shown))
    assert again.values == sc.values
    assert again.settings == sc.settings


def test_the_shown_file_gives_the_same_trace(tmp_path, capsys):
    assert main(["scenario", "gaydon-split", "--show"]) == 0
    shown = tmp_path / "shown.toml"
    shown.write_text(capsys.readouterr().out)
    text = shown.read_text()
    assert "[[friction.patches]]" in text and "# a number in (0, 2]" in text
    assert _trace_hash(str(shown)) == _trace_hash("gaydon-split")


def test_a_complete_file_of_today_with_the_old_names_loads_the_same(capsys):
    assert main(["scenario", str(COMPLETE)]) == 0
    captured = capsys.readouterr()
    warned = captured.err.strip().splitlines()
    assert len(warned) == 2, warned  # one line per renamed table
    assert "[controller_model] is now [nominal_model]" in warned[0]
    assert "[vehicle] is now [plant]" in warned[1]
    assert "0 keys differ from the defaults" in captured.out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        old = load_scenario(str(COMPLETE))
        assert old.settings == load_scenario("gaydon").settings
        assert _trace_hash(str(COMPLETE)) == _trace_hash("gaydon")


def test_an_old_name_in_set_is_renamed_with_one_warning():
    with pytest.warns(UserWarning, match="controller_model.mass is now nominal_model.mass"):
        sc = load_scenario("gaydon", ["controller_model.mass=1800"])
    assert sc.settings.nominal_model.mass == 1800.0


def test_a_file_says_only_what_it_changes(tmp_path):
    tyre = tmp_path / "tyres" / "soft.tir"
    tyre.parent.mkdir()
    tyre.write_text((ROOT / "models" / "passenger_car.tir").read_text())
    (tmp_path / "tyres" / "base.toml").write_text(
        'base = "gaydon-wet"\n[tyres]\nparams_file = "soft.tir"\n[speed]\nv_max = 18.0\n')
    child = tmp_path / "child.toml"
    child.write_text('base = "tyres/base.toml"\ndescription = "mine"\n[speed]\naccel = 0.5\n')
    sc = load_scenario(str(child))
    st = sc.settings
    assert (st.name, st.description) == ("child", "mine")  # its own, not inherited
    assert st.friction.mu == 0.5  # from gaydon-wet, two bases up
    assert (st.speed.v_max, st.speed.accel, st.speed.brake) == (18.0, 0.5, 0.4)
    assert st.tyres.params_file == tyre  # found beside the base that names it


def test_bad_bases_are_one_line(tmp_path, capsys):
    loop = tmp_path / "a.toml"
    loop.write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    for text, fragment in ((None, "leads back to this file"),
                           ('base = "gaydn"\n', "did you mean 'gaydon'"),
                           ("base = 3\n", "expected a scenario name or path")):
        if text is not None:
            loop.write_text(text)
        assert main(["run", str(loop), "--no-record", "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and fragment in err, err


def test_the_key_reference_is_generated_from_the_declarations():
    committed = (ROOT / "docs" / "scenario-keys.md").read_text()
    assert committed == key_reference(), \
        "regenerate: .venv/bin/emrac-sim scenario --keys > docs/scenario-keys.md"
    assert "`nominal_model.cornering_stiffness_scale`" in committed


def test_a_rule_of_the_owner_is_named_at_its_key():
    with pytest.raises(InputError) as err:
        load_scenario("gaydon", ["speed.v_start=30"])
    assert err.value.location == "speed.v_start" and "exceeds v_max" in err.value.message
    with pytest.raises(InputError) as err:
        load_scenario("gaydon", ["design.state_weights=[1.0]"])
    assert err.value.location == "design.state_weights"


def test_the_spin_side_slip_is_a_key_the_run_uses():
    # Gaydon's first corner: |β| up to 0.0014 rad in the first 40 s
    short = {"simulation.time_limit": 40.0}
    assert sim.run("gaydon", overrides=short).status == "time_limit"
    tight = sim.run("gaydon", overrides={**short, "simulation.spin_sideslip": 1e-3})
    assert tight.status == "spun"
