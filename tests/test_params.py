"""Parameter resolution: preset + --params FILE + --set dotted paths, and its error messages.

Most tests pass a small spec list explicitly (the resolution logic does not depend on which
parameters exist); the tests at the end check the real specs of the Rust core."""

import crackle.outputs.records
import math

import pytest

from conftest import needs_core
from crackle.base.errors import CrackleError
from crackle.config import params
from crackle.config import presets

SPECS = [
    {"name": "toughness", "symbol": "τ", "default": 0.5, "kind": "float", "equation": "5.2", "doc": "d"},
    {"name": "iterations", "symbol": "N_T", "default": 200.0, "kind": "int", "equation": "", "doc": "d"},
    {"name": "cracks_per_iteration", "symbol": "η", "default": 3.0, "kind": "int", "equation": "", "doc": "d"},
    {"name": "relax_rate", "symbol": "Δt", "default": 0.01, "kind": "float", "equation": "4.1", "doc": "d"},
    {"name": "propagation", "symbol": "α", "default": 0.5, "kind": "float", "equation": "5.3", "doc": "d"},
    {"name": "relax_steps", "symbol": "R", "default": 5.0, "kind": "int", "equation": "", "doc": "d"},
    {"name": "initial_shrinkage", "symbol": "c", "default": 0.1, "kind": "float", "equation": "4.8", "doc": "d"},
    {"name": "shrinkage_rate", "symbol": "c", "default": 0.0, "kind": "float", "equation": "4.13", "doc": "d"},
    {"name": "stress_noise", "symbol": "ψ", "default": 0.0, "kind": "float", "equation": "4.14", "doc": "d"},
    {"name": "slide_outline", "symbol": "", "default": 0.0, "kind": "int", "equation": "§4.1", "doc": "d"},
]


def setp(data, *assignments):
    for a in assignments:
        params.apply_set(data, a, SPECS)
    return data


def error_of(fn, *args, **kw) -> str:
    with pytest.raises(CrackleError) as exc:
        fn(*args, **kw)
    return str(exc.value)


def test_flat_and_prefixed_parameter_paths_are_the_same():
    assert setp({}, "toughness=0.1") == setp({}, "params.toughness=0.1") == {"params": {"toughness": 0.1}}


def test_int_parameters_become_ints_and_floats_floats():
    d = setp({}, "iterations=20.0", "toughness=1")
    assert d["params"]["iterations"] == 20 and type(d["params"]["iterations"]) is int
    assert d["params"]["toughness"] == 1.0 and type(d["params"]["toughness"]) is float


def test_set_into_list_of_tables():
    d = {"stress": [{"kind": "shrinkage", "amount": 0.5}, {"kind": "direction", "direction": [1, 0, 0]}]}
    setp(d, "stress.0.amount=0.6", "stress.1.direction=[0, 1, 0]")
    assert d["stress"][0] == {"kind": "shrinkage", "amount": 0.6}
    assert d["stress"][1]["direction"] == [0, 1, 0]
    setp(d, "stress.2.kind=impact")  # index == length appends a table
    assert d["stress"][2] == {"kind": "impact"}
    msg = error_of(params.apply_set, d, "stress.5.amount=1", SPECS)
    assert "stress" in msg and "3 entries" in msg
    assert "index" in error_of(params.apply_set, d, "stress.first.amount=1", SPECS)


def test_set_top_level_strings_without_quotes():
    assert setp({}, "mesh=builtin:plane?triangles=2000")["mesh"] == "builtin:plane?triangles=2000"
    assert setp({}, "name=123")["name"] == "123"  # a string key stays a string


@pytest.mark.parametrize(
    "assignment, near",
    [("toughnes=0.1", "toughness"), ("params.toughnes=0.1", "toughness"), ("iteration=3", "iterations"),
     ("stres.0.amount=1", "stress"), ("descripton=x", "description")],
)
def test_unknown_keys_name_the_nearest(assignment, near):
    msg = error_of(params.apply_set, {}, assignment, SPECS)
    assert f"did you mean '{near}'" in msg
    assert assignment.split("=")[0].split(".")[-1] in msg or assignment.split(".")[0] in msg


def test_unknown_key_far_from_everything_has_no_suggestion():
    msg = error_of(params.apply_set, {}, "zzzqqq=1", SPECS)
    assert "zzzqqq" in msg and "did you mean" not in msg


@pytest.mark.parametrize(
    "assignment, words",
    [("toughness=abc", ["toughness", "number", "abc"]), ("toughness=true", ["toughness", "number"]),
     ("toughness=nan", ["toughness", "finite"]), ("iterations=-1", ["iterations", "negative"]),
     ("cracks_per_iteration=2.5", ["cracks_per_iteration", "whole"]), ("toughness", ["KEY=VALUE"]),
     ("toughness.x=1", ["toughness", "sub-keys"]), ("seed=-3", ["seed", "non-negative"])],
)
@needs_core
def test_bad_values_are_refused_naming_the_key(assignment, words):
    msg = error_of(params.apply_set, {}, assignment, SPECS)
    for w in words:
        assert w in msg


@needs_core
def test_resolution_order_preset_then_file_then_set(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('mesh = "builtin:disk"\nseed = 7\n[params]\ntoughness = 0.3\niterations = 50\n'
                 '[[stress]]\nkind = "direction"\namount = 0.4\n')
    cfg = params.resolve("mud", f, ["iterations=20"], specs_=SPECS)
    mud = presets.load("mud")["params"]
    assert mud["toughness"] != 0.3 and mud["relax_rate"] != SPECS[3]["default"]
    assert cfg["params"]["toughness"] == 0.3  # file over preset
    assert cfg["params"]["iterations"] == 20  # --set over file
    assert cfg["params"]["propagation"] == mud["propagation"]  # preset over default
    assert cfg["params"]["relax_rate"] == mud["relax_rate"]
    assert cfg["mesh"] == "builtin:disk" and cfg["seed"] == 7 and cfg["name"] == "mud"
    assert cfg["stress"] == [{"kind": "direction", "amount": 0.4}]
    # every parameter present, defaults where nobody set one
    assert set(cfg["params"]) == {s["name"] for s in SPECS}


def test_default_preset_is_mud_or_the_one_the_file_names(tmp_path):
    assert params.resolve(specs_=SPECS)["name"] == "mud"
    f = tmp_path / "p.toml"
    f.write_text("[params]\ntoughness = 0.3\n")
    cfg = params.resolve(params_file=f, specs_=SPECS)
    assert cfg["params"]["toughness"] == 0.3 and cfg["params"]["propagation"] == 0.85  # mud underneath
    assert cfg["name"] == "mud" and cfg["mesh"] == "builtin:plane"
    f.write_text('preset = "nope"\n')
    assert "unknown preset 'nope'" in error_of(params.resolve, params_file=f, specs_=SPECS)


def test_other_sections_are_kept(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(
        'name = "x"\n[[fixed]]\nwhere = "z < 0.02"\n'
        '[[stages]]\nafter = 600\nreset_stress = true\nstress = [{ kind = "direction", amount = 0.4 }]\n'
        '[[sets]]\nparams = { toughness = 0.2 }\n'
    )
    cfg = params.resolve(params_file=f, specs_=SPECS)
    assert cfg["fixed"] == [{"where": "z < 0.02"}]
    assert cfg["stages"] == [{"after": 600, "reset_stress": True, "stress": [{"kind": "direction", "amount": 0.4}]}]
    assert cfg["sets"] == [{"params": {"toughness": 0.2}}]
    assert cfg["stress"] == []


def test_file_errors_name_the_file_and_the_key(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[params]\ntoughnes = 0.3\n")
    msg = error_of(params.resolve, params_file=f, specs_=SPECS)
    assert "bad.toml" in msg and "did you mean 'toughness'" in msg
    f.write_text("toughness = 0.3\n")  # a parameter outside [params]
    assert "params.toughness" in error_of(params.resolve, params_file=f, specs_=SPECS)
    f.write_text("stress = 3\n")
    assert "list of tables" in error_of(params.resolve, params_file=f, specs_=SPECS)
    f.write_text("[params\n")
    assert "not valid TOML" in error_of(params.resolve, params_file=f, specs_=SPECS)
    assert "not found" in error_of(params.resolve, params_file=tmp_path / "nope.toml", specs_=SPECS)


def test_recorded_keys_of_params_toml_are_accepted(tmp_path):
    f = tmp_path / "params.toml"
    f.write_text('preset = "mud"\nseed = 3\nscale = 1.5\nversion = "0.1.0"\nmesh = "builtin:plane"\n')
    cfg = params.resolve(params_file=f, specs_=SPECS)
    assert cfg["seed"] == 3 and cfg["preset"] == "mud" and "scale" not in cfg


def test_simulation_params_accepts_overrides_and_configs():
    flat = params.simulation_params({"toughness": 0.2}, SPECS)
    assert flat["params"]["toughness"] == 0.2 and flat["params"]["iterations"] == 200
    cfg = params.resolve("mud", specs_=SPECS)
    assert params.simulation_params(cfg, SPECS)["params"] == cfg["params"]
    assert "did you mean 'propagation'" in error_of(params.simulation_params, {"propagaton": 1}, SPECS)
    assert params.simulation_params(None, SPECS)["params"] == params.defaults(SPECS)


def test_unknown_preset_names_the_nearest():
    msg = error_of(presets.read, "mdu", SPECS)
    assert "did you mean 'mud'" in msg
    assert "unknown preset" in error_of(presets.read, "../mud", SPECS)


# --- against the real parameter specs of the Rust core ------------------------------------

THESIS_NAMES = [
    "toughness", "iterations", "cracks_per_iteration", "relax_steps", "relax_rate", "initial_shrinkage",
    "shrinkage_rate", "propagation", "shrinkage_noise", "stress_noise", "residual_boost",
]


@pytest.fixture
def core():
    from crackle import _core

    return _core


@needs_core
def test_core_specs_have_the_design_names_and_kinds(core):
    specs = core.param_specs()
    names = [s["name"] for s in specs]
    assert len(set(names)) == len(names)
    for n in THESIS_NAMES:
        assert n in names
    for s in specs:
        assert s["kind"] in ("float", "int") and math.isfinite(s["default"]) and s["doc"]
        if s["kind"] == "int":
            assert s["default"] == int(s["default"])


@needs_core
def test_every_shipped_preset_resolves(core):
    assert "mud" in presets.names()
    for name in presets.names():
        cfg = presets.load(name)
        assert cfg["name"] == name and cfg.get("figure") and cfg.get("description") and cfg.get("mesh")
        assert set(cfg["params"]) == {s["name"] for s in core.param_specs()}


@needs_core
def test_mud_preset_follows_fig_5_4(core):
    """Fig. 5.4: uniform shrinkage of the surface, α = 0.85, on a plane."""
    cfg = presets.load("mud")
    p = cfg["params"]
    assert cfg["figure"] == "Fig. 5.4" and cfg["mesh"].startswith("builtin:plane")
    assert p["propagation"] == 0.85
    assert p["initial_shrinkage"] > p["toughness"] and p["shrinkage_rate"] == 0.0
    # a patch of a larger flat: its outline slides (issue 12), rather than held or free
    assert cfg["fixed"] == [] and p["slide_outline"] == 1


@needs_core
def test_finish_is_a_recorded_boolean(core):
    assert params.resolve("mud")["finish"] is True  # Fig. 5.4 was finished (§6.4)
    assert "must be true or false" in error_of(params.check_config, {"finish": "yes"})

    d = crackle.outputs.records.params_dict(params.resolve("mud"), 0, "builtin:plane", 1.0)
    assert d["finish"] is True
