"""Bad input is refused where it is read, naming the file, field or parameter: duplicate
YAML keys, values that would be ignored, messages that stay short whatever the value, and
the grasp object's fields checked when the parameter is given."""

import re

import pytest

from flexgripper.contact.objects import parse_object, parse_object_text
from flexgripper.control.identified import against_mechanism, load_identified
from flexgripper.errors import InputError
from flexgripper.mechanism import load_mechanism
from flexgripper.nodes.params import (CONTROLLER_PARAMS, SIM_PARAMS, check_controller_mechanism,
                                      load_param_file, validate)
from flexgripper.paths import config_dir, config_path
from flexgripper.validate import parse_yaml, read_yaml, shown


def gripper_text() -> str:
    return config_path("gripper.yaml").read_text(encoding="utf-8")


def edited(tmp_path, old: str, new: str, name="gripper.yaml"):
    """The installed gripper with ``old`` replaced by ``new``, written to ``tmp_path``."""
    text = gripper_text()
    assert text.count(old) == 1, old
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


def alias_bomb(levels: int = 6) -> str:
    """A YAML flow list of ``levels`` anchors, each ten aliases of the one before: 10^6
    zeros once expanded, from a few hundred bytes."""
    parts = ["&a0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"]
    parts += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


def refused(fn, *args) -> InputError:
    with pytest.raises(InputError) as e:
        fn(*args)
    return e.value


# ------------------------------------------------------------------ 1. duplicate keys
def test_a_duplicate_key_in_a_mechanism_file_is_refused_with_file_key_and_line(tmp_path):
    path = edited(tmp_path, "plane: stress\n", "plane: stress\nplate_thickness: 0.6e-3\n")
    first = next(i for i, line in enumerate(path.read_text().splitlines(), 1)
                 if line.startswith("plate_thickness:"))
    e = refused(load_mechanism, path)
    text = str(e)
    assert text.startswith(f"{path}: ")
    assert "duplicate key 'plate_thickness'" in text
    assert f"first given at line {first}" in text
    assert re.search(rf"at line {first + 2}, column 1", text), text


def test_a_duplicate_key_in_a_nested_mapping_is_refused(tmp_path):
    path = edited(tmp_path, "{hinge: pivot_r, bridge: half}",
                  "{hinge: pivot_r, bridge: half, bridge: full}")
    assert "duplicate key 'bridge'" in str(refused(load_mechanism, path))


def test_a_duplicate_parameter_in_a_parameter_file_is_refused(tmp_path):
    text = config_path("sim.yaml").read_text(encoding="utf-8")
    path = tmp_path / "sim.yaml"
    path.write_text(text + "    publish_rate: 2000.0\n", encoding="utf-8")
    e = refused(load_param_file, path, "gripper_sim")
    assert e.where == str(path) and "duplicate key 'publish_rate'" in str(e)


def test_merge_keys_may_still_be_overridden():
    """A ``<<`` merge is a documented way to share fields: its keys are not duplicates."""
    doc = parse_yaml("base: &b {a: 1, b: 2}\nother: {<<: *b, a: 3}\n", "t.yaml")
    assert doc["other"] == {"a": 3, "b": 2}
    two = "b: &b {a: 1}\nc: &c {d: 1}\n"
    assert parse_yaml(two + "o: {<<: [*b, *c]}\n", "t.yaml")["o"] == {"a": 1, "d": 1}
    # two merges in one mapping: the second would drop the first's keys
    e = refused(parse_yaml, two + "o: {<<: *b, <<: *c}\n", "t.yaml")
    assert "line 3, column 13: duplicate key '<<'" in str(e) and "<<: [*a, *b]" in str(e)


def test_a_value_yaml_cannot_construct_is_refused_with_its_line():
    e = refused(parse_yaml, "name: x\nwhen: 2020-13-45\n", "t.yaml")
    assert str(e).startswith("t.yaml: not valid YAML at line 2") and "month" in str(e)


def test_the_shipped_yaml_files_still_load():
    for path in sorted(config_dir().glob("*.yaml")):
        read_yaml(path)
        if path.name.startswith("identified_tf"):
            load_identified(path)
        elif path.name not in ("sim.yaml", "controller.yaml"):
            load_mechanism(path)


def test_the_object_parameter_refuses_a_duplicate_key():
    e = refused(validate, {"object": "{preset: bead, friction: 0.2, friction: 0.3}"},
                SIM_PARAMS)
    assert "object: not valid YAML" in str(e) and "duplicate key 'friction'" in str(e)


# ------------------------------------------------------------ 2. values that are ignored
@pytest.mark.parametrize("field, value", [("mass", "1.0e-3"), ("inertia", "1.0e-9"),
                                          ("centroid", "[0.0, 0.8e-3]")])
def test_rigid_overrides_on_an_elastic_body_are_refused(tmp_path, field, value):
    path = edited(tmp_path, "  - name: shuttle\n", f"  - name: shuttle\n    {field}: {value}\n")
    e = refused(load_mechanism, path)
    assert e.where == str(path)
    assert any(p.startswith(f"bodies[1].{field}: ") and "body_model: rigid" in p
               for p in e.problems), e.problems


def test_rigid_overrides_are_taken_with_rigid_bodies(tmp_path):
    path = edited(tmp_path, "  - name: shuttle\n",
                  "  - name: shuttle\n    mass: 1.0e-3\n    inertia: 1.0e-9\n")
    rigid = tmp_path / "rigid.yaml"
    rigid.write_text(path.read_text() + "body_model: rigid\n", encoding="utf-8")
    spec = load_mechanism(rigid)
    assert spec.bodies[1].mass == 1e-3 and spec.bodies[1].inertia == 1e-9


def test_a_controller_mechanism_other_than_the_devices_is_refused():
    cp = validate({"mechanism": "fourbar"}, CONTROLLER_PARAMS)
    e = refused(check_controller_mechanism, cp, "gripper")
    assert e.where == "controller parameters"
    assert e.problems[0].startswith("mechanism: 'fourbar' is not the device's mechanism")
    check_controller_mechanism(cp, "fourbar")                   # the same file: taken
    check_controller_mechanism(validate({}, CONTROLLER_PARAMS), "gripper")   # empty: taken


def test_a_missing_controller_mechanism_is_named():
    cp = validate({"mechanism": "/no/such/gripper.yaml"}, CONTROLLER_PARAMS)
    e = refused(check_controller_mechanism, cp, "gripper")
    assert e.problems[0].startswith("mechanism: /no/such/gripper.yaml: no such file")


def test_transfer_function_names_are_checked_against_the_mechanism(tmp_path):
    text = config_path("identified_tf.yaml").read_text(encoding="utf-8")
    path = tmp_path / "tf.yaml"
    path.write_text(text.replace("  name: C.x", "  name: Q.y").replace("  name: piezo",
                                                                       "  name: nothing"))
    spec = load_mechanism(config_path("gripper.yaml"))
    assert against_mechanism(load_identified(config_path("identified_tf.yaml")), spec) == \
        ([], [])
    problems, warnings = against_mechanism(load_identified(path), spec)
    assert problems == []
    assert warnings == ["output.name: 'Q.y' is not the mechanism's controlled output C.x",
                        "input.name: 'nothing' is not an actuator of the mechanism (piezo)"]
    path.write_text(text.replace("  name: piezo", "  name: force"))   # (no mechanism named it)
    assert against_mechanism(load_identified(path), spec) == ([], [])
    path.write_text(text.replace("  unit: m\n", "  unit: rad\n"))
    problems, _ = against_mechanism(load_identified(path), spec)
    assert problems == ["output.unit: 'rad', but the mechanism's controlled output C.x is "
                        "in m"]


def test_a_transfer_function_of_another_axis_or_actuator_is_named_by_the_run(tmp_path):
    """The controller's check of its tf_file (both transports): an output in another unit
    than the controlled axis's is refused before the run, naming the file and the field;
    names that are not the mechanism's are logged as warnings, once each."""
    from flexgripper.standalone import Standalone, controller_parameters

    text = config_path("identified_tf.yaml").read_text(encoding="utf-8")
    bad = tmp_path / "rad.yaml"
    bad.write_text(text.replace("  unit: m\n", "  unit: rad\n"))
    e = refused(lambda: Standalone(controller=controller_parameters(
        overrides={"tf_file": str(bad)})))
    assert str(bad) in str(e) and "output.unit: 'rad'" in str(e)
    named = tmp_path / "named.yaml"
    named.write_text(text.replace("  name: C.x", "  name: Q.y"))
    run = Standalone(controller=controller_parameters(overrides={"tf_file": str(named)}))
    warned = [t for _, node, level, t in run.log.logs if level == "warn"]
    assert warned == [f"tf_file: {named}: output.name: 'Q.y' is not the mechanism's "
                      f"controlled output C.x"]
    assert not [t for *_, t in Standalone(controller=controller_parameters()).log.logs
                if "tf_file" in t]


# ------------------------------------------------------------------ 3. short messages
def test_shown_is_short_whatever_the_value():
    big = parse_yaml(f"v: {alias_bomb()}", "t")["v"]
    for value in (big, "x" * 100_000, 10 ** 5000, {i: i for i in range(1000)}):
        assert len(shown(value)) <= 80, shown(value)
    assert shown(big).startswith("a list of 6 items (")
    assert shown([1.5, 2.0]) == "[1.5, 2.0]" and shown("half") == "'half'"
    # short values whole, whatever their shape; an integer too long to print summarised
    assert shown(list(range(7))) == "[0, 1, 2, 3, 4, 5, 6]" and shown([[[[1]]]]) == "[[[[1]]]]"
    assert shown("a...b") == "'a...b'" and shown({i: i for i in range(5)}).startswith("{0: 0")
    assert shown([10 ** 5000]).startswith("a list of 1 item (")


@pytest.mark.parametrize("old, new, field", [
    ("material: aluminium ", "material: {name: al, youngs_modulus: BOMB, poisson_ratio: 0.3, "
                             "density: 2700, yield_strength: 2e8}\n#", "material: "
                                                                       "youngs_modulus"),
    ("ratios: [0.01, 0.01], modes: [1, 2]}", "ratios: [0.01, 0.01], frequencies: BOMB}",
     "damping.frequencies"),
    ("{hinge: pivot_r, bridge: half}", "{hinge: pivot_r, bridge: BOMB}",
     "sensors.strain_gauges[0].bridge"),
    ("    grounded: true\n", "    grounded: true\n    clamp: BOMB\n", "bodies[0].clamp"),
    ("  strain_gauges:\n", "  strain_gauges: {a: BOMB}\n  _x:\n", "sensors.strain_gauges"),
])
def test_a_huge_value_is_summarised_in_the_message(tmp_path, old, new, field):
    path = edited(tmp_path, old, new.replace("BOMB", alias_bomb()))
    e = refused(load_mechanism, path)
    mine = [p for p in e.problems if p.startswith(field + ":")]
    assert mine, e.problems
    assert all(len(p) < 300 for p in e.problems), [len(p) for p in e.problems]
    assert len(str(e)) < 2000


# ------------------------------------------------------------------ 4. the grasp object
@pytest.mark.parametrize("text, field", [
    ("{preset: [bead]}", "preset"),
    ("{preset: bead, diameter: 1.0e-300}", "diameter"),
    ("{preset: bead, diameter: 2.0}", "diameter"),
    ("{preset: bead, name: [a]}", "name"),
    ("{preset: bead, shape: [sphere]}", "shape"),
    ("{preset: bead, law: {a: 1}}", "law"),
    ("{preset: bead, density: 1.0e+9}", "density"),
    ("{preset: bead, mass: 1.0e-320}", "mass"),
    ("{preset: bead, youngs_modulus: .nan}", "youngs_modulus"),
    ("{preset: bead, friction: 50}", "friction"),
    ("{preset: bead, damping: -1}", "damping"),
    ("{preset: bead, tangential_ratio: 0}", "tangential_ratio"),
    ("{preset: bead, holder: {stiffness: 1.0e+9}}", "holder.stiffness"),
    ("{preset: bead, crush_pressure: .inf}", "crush_pressure"),
    ("{preset: cell, crush_strain: 1.0e-300}", "crush_strain"),
    ("{preset: bead, position: [0, 5]}", "position"),
    ("{shape: box, size: [1.0e-4, 0], law: linear, stiffness: 1.0}", "size[1]"),
    ("{preset: bead, shape: cylinder, length: 1.0e-12}", "length"),
])
def test_the_object_parameter_is_checked_when_given(text, field):
    e = refused(validate, {"object": text}, SIM_PARAMS)
    assert any(p.startswith(f"object: {field}: ") for p in e.problems), e.problems


def test_object_ranges_name_their_unit():
    e = refused(parse_object, {"preset": "bead", "density": 1e9})
    assert e.problems == ["density: must be from 1 to 100000 kg/m^3, got 1e+09 (aerogel to "
                          "osmium)"]
    e = refused(parse_object, {"preset": "bead", "diameter": 1e-300})
    assert "1e-09 to 1 m" in e.problems[0]


def test_the_object_position_parameter_is_checked_when_given():
    for text in ("[0, nine]", "[0, 1.0e+3]", "[.nan, 0]", "{a: 1, a: 2}"):
        e = refused(validate, {"object_position": text}, SIM_PARAMS)
        assert e.problems[0].startswith("object_position: "), e.problems
    assert validate({"object_position": "[0, 9.4e-3]"}, SIM_PARAMS)["object_position"]


def test_good_objects_are_taken():
    params = validate({"object": "{preset: bead, friction: 0.2}"}, SIM_PARAMS)
    assert params["object"] == "{preset: bead, friction: 0.2}"
    assert parse_object_text("cell").name == "cell"
    tiny = parse_object({"preset": "bead", "diameter": 1e-9})
    assert tiny.diameter == 1e-9
