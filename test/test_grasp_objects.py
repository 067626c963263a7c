"""Which object ``flexgripper run --scenario grasp`` grasps: the sim parameters' ``object``
when they name one (a preset, a preset changed, an object of its own), else the --object
presets; and the grasp runs on that object, not on the preset of its name."""

from types import SimpleNamespace

import pytest

from flexgripper.cli import grasp
from flexgripper.errors import InputError
from flexgripper.standalone import sim_parameters

BIG = ("{name: big_bead, shape: sphere, diameter: 0.21e-3, law: hertz, youngs_modulus: "
       "72e9, poisson_ratio: 0.22, density: 2500, friction: 0.4}")


def chosen(object_text=None, objects=None, grip=None):
    params = sim_parameters(overrides={"object": object_text} if object_text else None)
    return grasp._objects(SimpleNamespace(object=objects, grip_force=grip), params)


@pytest.mark.parametrize("text", [None, "bead", "'bead'", "{preset: bead}", "bead # c"])
def test_the_presets_by_default(text):
    """The default bead, however it is written, leaves the choice to --object."""
    assert chosen(text) == [("bead", None, None), ("cell", None, None)]
    assert chosen(text, objects=["cell"], grip=5e-6) == [("cell", None, 5e-6)]


@pytest.mark.parametrize("text, grip, want", [
    ("cell", None, ("cell", "cell", 20e-6)),
    ("{preset: cell}", None, ("cell", "{preset: cell}", 20e-6)),
    ("{preset: bead, friction: 0.3}", None, ("bead_changed", "{preset: bead, friction: 0.3}",
                                             1e-3)),
    (BIG, 2e-3, ("big_bead", BIG, 2e-3)),
])
def test_the_sim_parameters_object(text, grip, want):
    assert chosen(text, grip=grip) == [want]


@pytest.mark.parametrize("text, name", [(BIG, "big_bead"), (
    "{name: cell, shape: sphere, diameter: 1e-3, youngs_modulus: 1e9}", "cell")])
def test_an_object_of_its_own_needs_a_grip_force(text, name):
    """Even one named as a preset is (its grip force is not the preset's)."""
    with pytest.raises(InputError, match="--grip-force: needed to grasp the sim parameters' "
                                         f"object '{name}'"):
        chosen(text)


def test_the_object_is_named_in_one_place():
    with pytest.raises(InputError, match="--object bead: the sim parameters name the object "
                                         "too"):
        chosen("cell", objects=["bead"])


def test_the_grasp_runs_on_the_sim_parameters_object(monkeypatch):
    """The device is built with the object's own text (before, the preset of its name
    replaced it: a friction of 0.3 was grasped as the bead's 0.4)."""
    import flexgripper.standalone as standalone

    seen = {}

    class Stop(Exception):
        pass

    def capture(mechanism, params, **kw):
        seen.update(params)
        raise Stop

    monkeypatch.setattr(standalone, "Standalone", capture)
    text = "{preset: bead, friction: 0.3}"
    with pytest.raises(Stop):
        grasp.run_grasp("glass_bead", 1e-3, sim=sim_parameters(overrides={"object": text}),
                        object_text=text)
    assert seen["object"] == text
