"""Scenario files: schema, messages, TOML, overrides, robots by name, injection, shipped files, docs."""

from __future__ import annotations

import copy
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from vsform.build import build_system
from vsform.config import docs
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.config.overrides import apply_overrides, parse_override
from vsform.config.scenario import Scenario
from vsform.config.starter import STARTER_TOML, STARTER_YAML
from vsform.errors import ScenarioError
from vsform.sim.check import check
from vsform.sim.run import simulate

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "scenarios").glob("*.yaml"))
EXAMPLES = sorted((ROOT / "examples" / "scenarios").iterdir())
NEW_SHIPPED = ["hexagon-lemniscate", "rotating-expanding", "grid-20", "dynamic-heavy"]


def small() -> dict:
    """Three robots on a path graph, non-unit gains, a perturbation."""
    return {
        "name": "small",
        "duration": 6.0,
        "output_step": 0.1,
        "reference": {"type": "unicycle", "v": 1.1, "omega": "0.3*sin(0.5*t) + 0.1"},
        "defaults": {"gains": {"c_x": 1.7, "c_y": 9.0, "c_theta": 1.3}},
        "robots": [
            {"name": "left", "pose": [0.2, 0.9, 0.1], "place": [0, 1]},
            {"name": "mid", "pose": [0.1, -0.1, 0.0], "place": [0, 0]},
            {"name": "right", "pose": [-0.2, -1.1, 0.2], "place": [0, -1]},
        ],
        "graph": {"topology": "path", "coupling": {"ct_x": 0.6, "ct_y": 4.0, "ct_theta": 0.35}},
        "perturbations": [{"time": 3.0, "robot": 2, "displacement": [0.3, 0.1]}],
    }


def error_of(data: dict, source: str = "my.yaml", overrides: tuple[str, ...] = ()) -> str:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source, overrides)
    return str(info.value)


# --- messages --------------------------------------------------------------------------------------


def test_message_names_file_field_rule_and_value():
    d = small()
    d["robots"][1]["pose"] = [1, 2]
    assert error_of(d) == "my.yaml: robots[2].pose: expected 3 numbers (x, y, theta); got 2"


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        (("duration",), -3, "my.yaml: duration: expected a number > 0; got -3"),
        (("duration",),
         "soon", "my.yaml: duration: expected a number (or a constant expression such as 'pi/3'); got 'soon'"),
        (("duration",), True, "my.yaml: duration: expected a number; got True"),
        (("duration",), math.inf, "my.yaml: duration: expected a finite number; got inf"),
        (("law",),
         "dynamc", "my.yaml: law: expected one of 'kinematic', 'dynamic'; got 'dynamc' (did you mean 'dynamic'?)"),
        (("seed",), 2.5, "my.yaml: seed: expected a whole number; got 2.5"),
        (("tracking_only",), "maybe", "my.yaml: tracking_only: expected true or false; got 'maybe'"),
        (("graph", "topology"), "rnig", "did you mean 'ring'?"),
        (("graph", "coupling", "ct_y"), -1, "my.yaml: graph.coupling.ct_y: expected a number >= 0; got -1"),
        (("robots", 0, "mass"), 0, "my.yaml: robots[1].mass: expected a number > 0; got 0"),
        (("robots", 2, "place"), [1], "my.yaml: robots[3].place: expected 2 numbers (p_x, p_y); got 1"),
        (("robots", 0, "velocity"), [1, 2, 3], "my.yaml: robots[1].velocity: expected 2 numbers (v, omega); got 3"),
        (("robots", 0,
         "pose"), "origin", "my.yaml: robots[1].pose: expected a list of 3 numbers (x, y, theta); got 'origin'"),
        (("robots",), [], "my.yaml: robots: expected at least 1 item(s); got 0"),
        (("robots",), 4, "my.yaml: robots: expected a list; got 4"),
        (("reference", "type"), "circle",
         "my.yaml: reference.type: expected one of 'unicycle', 'path' or the key of a registered one"),
        (("perturbations", 0,
         "time"), 60, "my.yaml: perturbations[1].time: expected a time within the duration 6 s; got 60"),
        (("perturbations", 0,
         "robot"), "lft", "my.yaml: perturbations[1].robot: no robot named 'lft' (did you mean 'left'?)"),
        (("perturbations", 0, "robot"), 9, "my.yaml: perturbations[1].robot: expected a robot number in 1..3; got 9"),
        (("integrator",), {"method": "euler"}, "my.yaml: integrator.method: expected one of 'LSODA', "),
    ],
)
def test_messages(path, value, expected):
    d = small()
    cur = d
    for p in path[:-1]:
        cur = cur[p]
    cur[path[-1]] = value
    assert expected in error_of(d)


def test_unknown_key_suggests_nearest_known_one():
    d = small()
    d["duraton"] = 3
    msg = error_of(d)
    assert msg.startswith("my.yaml: duraton: unknown key (did you mean 'duration'?); known keys here: name,")
    d = small()
    d["robots"][0]["gains"] = {"cx": 2}
    assert "my.yaml: robots[1].gains.cx: unknown key (did you mean 'c_x'?)" in error_of(d)
    d = small()
    d["reference"]["omgea"] = 1
    assert "reference.omgea: unknown key (did you mean 'omega'?)" in error_of(d)


def test_several_problems_one_line_each():
    d = small()
    d["duration"] = -1
    d["robots"][0]["mass"] = -2
    lines = error_of(d).splitlines()
    assert len(lines) == 2
    assert all(line.startswith("my.yaml: ") for line in lines)


def test_graph_problems_are_found_at_load_time():
    d = small()
    d["graph"] = {"topology": "grid", "rows": 2}
    assert "graph.rows: 3 robots do not fill a grid of 2 rows" in error_of(d)
    d["graph"] = {"edges": [{"between": ["left", 1]}]}
    assert "graph.edges[1].between: an edge joins two different robots" in error_of(d)
    d["graph"] = {"edges": [{"between": [1, 2]}, {"between": ["mid", "left"]}]}
    assert "graph.edges[2].between: the edge 2-1 is already graph.edges[1]" in error_of(d)


def test_not_a_mapping_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="top level"):
        scenario_from_dict([1, 2], "x.yaml")
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.yaml")
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(20_000_000)
    with pytest.raises(ScenarioError, match="too large"):
        load_scenario(big)


# --- numbers and expressions --------------------------------------------------------------------------


def test_numbers_accept_yaml_exponents_and_constant_expressions():
    d = small()
    d["integrator"] = {"rtol": "1e-7", "atol": "2.5e-8"}  # what YAML 1.1 gives for 1e-7
    d["defaults"]["gains"]["c_theta"] = "pi/3"
    sc = scenario_from_dict(d)
    assert sc.integrator.rtol == 1e-7 and sc.integrator.atol == 2.5e-8
    assert sc.defaults.gains.c_theta == pytest.approx(math.pi / 3, rel=1e-15)
    assert isinstance(sc.robots[0].pose[0], float)


def test_expressions_kept_as_written():
    d = small()
    d["robots"][0]["pose"] = [0.2, 0.9, "pi/7"]
    sc = scenario_from_dict(d)
    assert sc.robots[0].pose[2] == "pi/7"
    assert build_system(sc).initial_state[0, 2] == pytest.approx(math.pi / 7, abs=1e-15)


SENTINEL = "vsform-injected"

INJECTIONS = [
    f"__import__('os').system('touch {SENTINEL}')",
    f"__import__('subprocess').call(['touch', '{SENTINEL}'])",
    "t.__class__.__base__.__subclasses__()",
    "().__class__",
    f"(lambda: __import__('os').system('touch {SENTINEL}'))()",
    "[t for t in (1, 2)]",
    "{t: 1 for t in (1, 2)}",
    "sum(t for t in (1, 2))",
    f"open('{SENTINEL}', 'w')",
    "'abc'",
    "f'{t}'",
    "b'x'",
    "9**9**9",
    "((((9**64)**64)**64)**64)",
    "exp(exp(exp(100)))",
    "t**exp(exp(exp(100)))",
    "1e400",
    "10**1000",
    "t if t else 1",
    "(t := 3)",
    "t[0]",
    "t < 1",
    "t and 1",
    "sin(t, t)",
    "sin(x=t)",
    "eval('1')",
    "exec('x=1')",
    "sin(" * 100 + "t" + ")" * 100,
    "+".join(["t"] * 2000),
    "1" * 100_000,
]


@pytest.mark.parametrize("payload", INJECTIONS, ids=range(len(INJECTIONS)))
@pytest.mark.parametrize("field", ["reference.omega", "robots.place", "robots.pose", "perturbations.heading",
                                   "defaults.gains.c_x"])
def test_injection_rejected_without_executing(payload, field, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    d = small()
    if field == "reference.omega":
        d["reference"]["omega"] = payload
    elif field == "robots.place":
        d["robots"][1]["place"] = [payload, 0]
    elif field == "robots.pose":
        d["robots"][1]["pose"] = [0, 0, payload]
    elif field == "perturbations.heading":
        d["perturbations"][0]["heading"] = payload
    else:
        d["defaults"]["gains"]["c_x"] = payload
    t0 = time.perf_counter()
    msg = error_of(d)
    assert time.perf_counter() - t0 < 2.0
    assert not (tmp_path / SENTINEL).exists()
    assert len(msg) < 1500  # never the whole of a huge input
    where = {"reference.omega": "reference.omega", "robots.place": "robots[2].place[1]",
             "robots.pose": "robots[2].pose[3]", "perturbations.heading": "perturbations[1].heading",
             "defaults.gains.c_x": "defaults.gains.c_x"}[field]
    assert f"my.yaml: {where}: " in msg


@pytest.mark.parametrize("payload", INJECTIONS[:8], ids=range(8))
def test_injection_through_set_rejected(payload, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(small(), "my.yaml", [f"reference.x={payload}", "reference.type=path", "reference.y=0"])
    assert not (tmp_path / SENTINEL).exists()
    assert "reference" in str(info.value)


def test_yaml_tags_and_alias_bombs_rejected(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    tagged = tmp_path / "tag.yaml"
    tagged.write_text(f"!!python/object/apply:os.system ['touch {SENTINEL}']\n")
    with pytest.raises(ScenarioError, match="invalid YAML"):
        load_scenario(tagged)
    assert not (tmp_path / SENTINEL).exists()
    lines = ["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for k in "bcdefghi":
        prev = chr(ord(k) - 1)
        lines.append(f"{k}: &{k} [*{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}]")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(lines) + "\nduration: 1\nreference: {type: path, x: t, y: 0}\nrobots: *i\n")
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as info:
        load_scenario(bomb)
    assert time.perf_counter() - t0 < 5.0
    assert len(str(info.value)) < 10_000  # bounded: at most 20 lines, each value shortened
    assert "unknown key" in str(info.value) and "robots[1]" in str(info.value)


def test_a_key_given_twice_is_refused_at_any_depth(tmp_path):
    """PyYAML keeps the last of two equal keys silently; a scenario file must not lose a value that way."""
    text = yaml.safe_dump(small(), sort_keys=False)
    nested = tmp_path / "nested.yaml"
    nested.write_text(text.replace("reference:\n", "reference:\n  v: 3\n", 1))
    with pytest.raises(ScenarioError, match=r"nested.yaml: invalid YAML: .*found the key 'v' twice"):
        load_scenario(nested)
    merged = tmp_path / "merged.yaml"  # a merge key followed by an override is not a repeated key
    merged.write_text("common: &c {v: 1.0, omega: 0.2}\n" + text.replace("reference:\n", "reference:\n  <<: *c\n", 1))
    data = yaml.safe_load(merged.read_text())
    data.pop("common")
    from vsform.config.load import read_scenario_data

    assert read_scenario_data(merged)["reference"] == data["reference"]


def test_no_code_path_evaluates_text():
    """No module of vsform calls eval/exec, sympy's string parser, or an unsafe YAML/pickle loader."""
    pattern = re.compile(r"\b(eval|exec|parse_expr|yaml\.load|yaml\.unsafe_load|pickle\.loads?)\(")
    offenders = []
    for path in (ROOT / "src" / "vsform").rglob("*.py"):
        for k, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#")[0]
            if pattern.search(code):
                offenders.append(f"{path.name}:{k}: {line.strip()}")
    assert not offenders


def test_sympify_never_sees_user_text(monkeypatch):
    """Loading a scenario full of expressions and building its system never hands text to sympify."""
    import sympy

    original = sympy.sympify

    def guarded(a, *args, **kwargs):
        if isinstance(a, str):
            raise AssertionError(f"sympify called on text {a!r}")
        return original(a, *args, **kwargs)

    monkeypatch.setattr(sympy, "sympify", guarded)
    monkeypatch.setattr(sympy.core, "sympify", guarded)
    d = small()
    d["robots"][0]["place"] = ["0.3*cos(0.2*t)", "1 + 0.1*sin(t)"]
    d["robots"][1]["pose"] = ["sqrt(2)/10", 0, "pi/9"]
    system = build_system(scenario_from_dict(d))
    system.evaluate(np.array([0.0, 1.0]), np.repeat(system.initial_state[None], 2, axis=0))


@settings(max_examples=60, deadline=None)
@given(st.text(max_size=40))
def test_any_text_in_any_field_gives_a_scenario_or_a_scenario_error(text):
    for key in ("duration", "reference.omega", "robots[2].pose[3]", "graph.topology", "robots[1].name",
                "perturbations[1].robot"):
        try:
            sc = scenario_from_dict(small(), "h.yaml", [f"{key}={text}"])
        except ScenarioError as exc:
            assert str(exc).startswith(("h.yaml: ", "--set "))
        else:
            assert isinstance(sc, Scenario)


# --- robots by name or number --------------------------------------------------------------------------


def test_robots_by_name_or_number_give_the_same_system():
    by_number = small()
    by_number["graph"] = {"edges": [{"between": [1, 2], "ct_x": 0.7}, {"between": [2, 3]}]}
    by_name = copy.deepcopy(by_number)
    by_name["graph"]["edges"] = [{"between": ["left", "mid"], "ct_x": 0.7}, {"between": ["mid", "right"]}]
    by_name["perturbations"][0]["robot"] = "mid"
    by_text = copy.deepcopy(by_number)
    by_text["graph"]["edges"][1]["between"] = ["2", "3"]
    systems = [build_system(scenario_from_dict(d)) for d in (by_number, by_name, by_text)]
    for s in systems[1:]:
        assert np.array_equal(s.graph.edges, systems[0].graph.edges)
        assert np.array_equal(s.graph.ct_x, systems[0].graph.ct_x)
        assert s.jumps == systems[0].jumps


def test_default_names_and_numeric_names_refused():
    d = small()
    for r in d["robots"]:
        del r["name"]
    d["perturbations"][0]["robot"] = "r3"
    sc = scenario_from_dict(d)
    assert sc.robot_names() == ["r1", "r2", "r3"] and sc.robot_index("r3", "x") == 2
    d["robots"][0]["name"] = "7"
    assert "robots[1].name: expected a name that is not empty and not a number" in error_of(d)


# --- overrides ------------------------------------------------------------------------------------------


def test_parse_override():
    assert parse_override("robots[2].gains.c_x=3") == (["robots", 2, "gains", "c_x"], "3")
    assert parse_override("robots.2.pose = [1, 2, 3]") == (["robots", 2, "pose"], " [1, 2, 3]")
    assert parse_override("robots[leader].mass=2") == (["robots", "leader", "mass"], "2")
    assert parse_override("reference.x=t==1")[1] == "t==1"
    for bad in ("duration", "=3", "robots[0].mass=1", "2.x=1", "a..b=1", "a[]=1"):
        with pytest.raises(ScenarioError, match="--set"):
            parse_override(bad)


def test_overrides_are_typed_by_the_schema():
    sc = scenario_from_dict(small(), "s", [
        "duration=4", "name=001", "robots[mid].gains.c_x=2.5", "robots.1.pose=[0, 0, pi/2]",
        "tracking_only=yes", "graph={topology: ring}", "integrator.rtol=1e-7", "robots[3].name=yes",
        "perturbations[1].robot=yes", "description=", "robots[1].place[2]=0.5*sin(t)",
    ])
    assert sc.duration == 4.0 and sc.name == "001" and sc.robots[1].gains.c_x == 2.5
    assert sc.robots[0].pose == (0.0, 0.0, "pi/2") and sc.robots[0].place[1] == "0.5*sin(t)"
    assert sc.tracking_only is True and sc.graph.topology == "ring" and sc.integrator.rtol == 1e-7
    assert sc.robots[2].name == "yes" and sc.perturbations[0].robot == "yes" and sc.description == ""


def test_overrides_append_and_replace_lists():
    sc = scenario_from_dict(small(), "s", ["robots[4]={pose: [0, -2, 0], place: [0, -2]}", "perturbations=[]"])
    assert sc.n_robots == 4 and sc.perturbations == []
    sc = scenario_from_dict(small(), "s", ["perturbations[2]={time: 1, robot: right}"])
    assert len(sc.perturbations) == 2


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("robots[7].mass=2",
         "--set 'robots[7].mass=2': robots has 3 item(s); expected an index in 1..3 (or 4 to append)"),
        ("robots[bob].mass=2", "robots has no item named 'bob'"),
        ("duration.x=1", "duration is 6.0, which has no key 'x'"),
        ("robots.x=1", "robots has no item named 'x'"),
        ("integrator.rtoll=1e-6", "s: integrator.rtoll: unknown key (did you mean 'rtol'?)"),
        ("duration=-1", "s: duration: expected a number > 0; got -1 (from --set 'duration=-1')"),
        ("robots[2].pose=[1, 2]", "s: robots[2].pose: expected 3 numbers (x, y, theta); got 2 (from --set"),
        ("law=dynamc", "(did you mean 'dynamic'?) (from --set 'law=dynamc')"),
        ("reference.omega=[1, 2", "--set 'reference.omega=[1, 2': invalid value"),
    ],
)
def test_override_errors(override, expected):
    assert expected in error_of(small(), "s", (override,))


def test_overrides_do_not_change_the_input():
    d = small()
    before = copy.deepcopy(d)
    apply_overrides(d, ["duration=9", "robots[1].pose[1]=4"])
    assert d == before


# --- file formats and round trips -------------------------------------------------------------------------


def test_toml_and_yaml_starters_are_the_same_scenario(tmp_path):
    (tmp_path / "s.yaml").write_text(STARTER_YAML)
    (tmp_path / "s.toml").write_text(STARTER_TOML)
    a, b = load_scenario(tmp_path / "s.yaml"), load_scenario(tmp_path / "s.toml")
    assert a == b
    assert check(a).ok


def test_resolved_scenario_round_trip_is_exact(tmp_path):
    sc = scenario_from_dict(small(), "s", ["duration=4"])
    path = tmp_path / "resolved.yaml"
    path.write_text(sc.to_yaml())
    again = load_scenario(path)
    assert again == sc
    assert yaml.safe_load(again.to_yaml()) == yaml.safe_load(sc.to_yaml())
    a, b = simulate(sc), simulate(again)
    for name in ("t", "pose", "velocity", "desired", "error", "place"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


# --- shipped scenarios and examples ---------------------------------------------------------------------


def _short(path: Path, duration: float = 3.0) -> Scenario:
    sc = load_scenario(path)
    over = [f"duration={min(duration, sc.duration)}"]
    if any(p.time > duration for p in sc.perturbations):
        over.append("perturbations=[]")
    return load_scenario(path, over)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_scenario_loads_checks_and_runs(path):
    sc = load_scenario(path)
    assert sc.name == path.stem
    assert check(sc).ok, check(sc).text()
    res = simulate(_short(path))
    assert np.all(np.isfinite(res.pose))


def test_the_new_shipped_scenarios_exist():
    assert {p.stem for p in SHIPPED} >= set(NEW_SHIPPED) | {
        "kinematic-connected", "kinematic-disconnected", "dynamic-connected", "dynamic-disconnected",
        "experiment-coupled", "experiment-uncoupled"}
    hexagon = load_scenario(ROOT / "scenarios" / "hexagon-lemniscate.yaml")
    assert hexagon.n_robots == 6 and hexagon.graph.topology == "ring" and hexagon.reference.type == "path"
    grid = load_scenario(ROOT / "scenarios" / "grid-20.yaml")
    assert grid.n_robots == 20 and grid.graph.topology == "grid"
    heavy = build_system(load_scenario(ROOT / "scenarios" / "dynamic-heavy.yaml"))
    assert heavy.law == "dynamic" and np.all(heavy.mass != 1) and np.all(heavy.inertia != 1)
    rot = load_scenario(ROOT / "scenarios" / "rotating-expanding.yaml")
    assert all(isinstance(c, str) and "t" in c for r in rot.robots for c in r.place)


@pytest.mark.parametrize("name", NEW_SHIPPED)
def test_new_shipped_scenarios_converge(name):
    """Each richer scenario converges: I ends far below its peak, every robot near its place."""
    from vsform.result import formation_index, tracking_error_norm

    res = simulate(load_scenario(ROOT / "scenarios" / f"{name}.yaml"))
    index = formation_index(res)
    assert index[-1] < 1e-4 * index.max()
    assert tracking_error_norm(res)[-1].max() < 1e-3


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_every_example_loads_checks_and_runs(path):
    text = path.read_text()
    assert text.startswith("# Feature: ")
    sc = load_scenario(path)
    assert check(sc).ok, check(sc).text()
    res = simulate(sc)
    from vsform.result import formation_index

    assert formation_index(res)[-1] < 1e-2 * formation_index(res).max()


# --- docs/scenario.md ---------------------------------------------------------------------------------------


def test_docs_scenario_md_is_up_to_date():
    doc = ROOT / "docs" / "scenario.md"
    current = doc.read_text(encoding="utf-8") if doc.exists() else ""
    assert current == docs.scenario_reference(), "docs/scenario.md is stale: run `python -m vsform.config.docs`"


def test_docs_cover_every_key_with_a_description():
    text = docs.scenario_reference()
    for model, _ in docs._paths(Scenario).items():
        assert f"## {model.__name__}" in text
        for key, field in model.model_fields.items():
            assert field.description, f"{model.__name__}.{key} has no description"
            assert f"| `{key}` |" in text


def test_docs_units():
    assert docs.split_unit("mass m_i [kg] (default 1)") == ("mass m_i (default 1)", "kg")
    assert docs.split_unit("tracking gain [-]") == ("tracking gain", "1 (dimensionless)")
    assert docs.split_unit("free text") == ("free text", "")
    text = docs.scenario_reference()
    assert "| `duration` | number (> 0) | s | **required** |" in text
    assert "| `pose` | [number or constant expression, number or constant expression, number or constant " \
           "expression] | m, m, rad | **required** |" in text


def test_unknown_file_suffix_is_refused(tmp_path):
    p = tmp_path / "mine.txt"
    p.write_text("duration: 5\n")
    with pytest.raises(ScenarioError, match=r"mine\.txt: expected a \.yaml, \.yml or \.toml file"):
        load_scenario(p)


def test_reference_type_is_inferred_from_its_keys_and_sizes_are_bounded():
    d = small()
    d["reference"] = {"v": 1.0, "omega": "0.3"}
    assert scenario_from_dict(d, "x").reference.type == "unicycle"
    d["reference"] = {"x": "t", "y": "0.5*sin(t)"}
    assert scenario_from_dict(d, "x").reference.type == "path"
    d["reference"] = {"v": 1.0, "x": "t"}
    assert "expected a 'type' key" in error_of(d)
    d = small()
    d["output_step"] = 1e-9
    assert "output_step: 1e-09 s gives" in error_of(d)
    d = small()
    d["sample_period"] = 1e-8
    assert "sample_period: 1e-08 s gives" in error_of(d)


def test_latencies_beyond_the_run_are_refused():
    d = small()
    d.update(sample_period=0.05, sensing={"latency": 6.0})
    assert "sensing.latency: expected less than the duration 6 s" in error_of(d)
    d.update(sensing=None, actuation={"latency": 7.5})
    assert "actuation.latency: expected less than the duration 6 s" in error_of(d)
    d.update(actuation={"latency": 0.1}, sensing={"latency": 0.2})
    scenario_from_dict(d, "x")
