"""Verification of the default model and of the refusals of config/handarm.yaml.

Each refusal mutates a deep copy of the YAML as read by yaml.safe_load, calls
build_model and checks the ConfigError names the dotted key at fault.
"""
import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from handarm_ros.core import CONTROL_NAMES, ConfigError, build_model, load_model
from handarm_ros.core.config_schema import number

PI = math.pi
CONFIG = Path(__file__).resolve().parents[1] / "config" / "handarm.yaml"

# Reaction unknowns per joint type, section 6.1.12 with the joint types of 4.1:
# a controlled joint transmits all 6 components (the driving one included),
# a free cylindrical joint 5, a universal joint 4, a spherical joint 3.
UNKNOWNS = {
    "controlled_cylindrical": 6,
    "controlled_prismatic": 6,
    "free_cylindrical": 5,
    "universal": 4,
    "spherical": 3,
}


def refused(raw, mutate):
    """The ConfigError build_model raises for a mutated copy of the YAML."""
    data = copy.deepcopy(raw)
    mutate(data)
    with pytest.raises(ConfigError) as exc:
        build_model(data)
    return exc.value


# --------------------------------------------------------------------------- the default model


def test_default_model_tables(model):
    assert len(model.body_names) == 45
    assert len(set(model.body_names)) == 45
    assert len(model.joints) == 61 and len(set(model.joint_names)) == 61
    assert len(model.point_names) == 115 and len(set(model.point_names)) == 115
    names = tuple(a.name for a in model.actuators)
    expected = tuple(f"arm_joint_{i}" for i in range(1, 8)) + ("thumb_rotation_joint",) + tuple(
        f"finger_{d}_actuator" for d in range(1, 6))
    assert names == expected == CONTROL_NAMES
    assert [a.kind for a in model.actuators] == ["servo"] * 8 + ["linear"] * 5
    # the 13 controlled joints are exactly the 13 actuators
    controlled = [j.name for j in model.joints if j.thesis_type.startswith("controlled")]
    assert tuple(controlled) == CONTROL_NAMES


def test_joint_types_give_270_reaction_unknowns(model):
    counts = {}
    for j in model.joints:
        counts[j.thesis_type] = counts.get(j.thesis_type, 0) + 1
    # Section 4.1: arm O1..O7 and thumb O8 controlled cylindrical; per finger one
    # prismatic O11, universal O12 O15 O17, spherical A B D, free cylindrical
    # O13 O14 O16; the thumb four-bar adds universal O9, spherical F, free O10.
    assert counts == {
        "controlled_cylindrical": 8,
        "controlled_prismatic": 5,
        "universal": 1 + 3 * 5,
        "spherical": 1 + 3 * 5,
        "free_cylindrical": 1 + 3 * 5,
    }
    assert sum(UNKNOWNS[j.thesis_type] for j in model.joints) == 270
    # ... and 270 equations: 6 per body (section 6.1.12)
    assert 6 * len(model.body_names) == 270


def test_cut_joints_are_the_spherical_loop_closures(model):
    cut = [j.name for j in model.joints if j.cut]
    expected = ["thumb_rotation_joint_F"] + [f"finger_{d}_joint_{p}" for d in range(1, 6) for p in "ABD"]
    assert cut == expected
    assert all(j.thesis_type == "spherical" for j in model.joints if j.cut)
    # the tree has one parent joint per body: 45 bodies, 45 tree joints
    tree = [j for j in model.joints if not j.cut]
    assert len(tree) == 45
    assert sorted(j.child for j in tree) == list(range(45))


def test_masses(model):
    assert np.all(model.mass > 0)
    total = float(np.sum(model.mass))
    assert total > 0
    # sum written out from the YAML: 10 bodies + 4 long fingers + 1 thumb finger
    raw = yaml.safe_load(CONFIG.read_text())
    expect = sum(b["mass"] for b in raw["bodies"].values())
    expect += 4 * sum(b["mass"] for b in raw["linkages"]["long"]["bodies"].values())
    expect += sum(b["mass"] for b in raw["linkages"]["thumb"]["bodies"].values())
    assert total == pytest.approx(expect, rel=1e-12)  # a sum of 45 floats, rounding only
    assert model.mass[model.body_index("arm_link_3")] == 0.122779


def test_inertias_symmetric_positive_definite(model):
    for name, j in zip(model.body_names, model.inertia, strict=True):
        np.testing.assert_array_equal(j, j.T, err_msg=name)
        ev = np.linalg.eigvalsh(j)
        assert ev[0] > 0, name
        # a physical body: each principal moment at most the sum of the others
        assert ev[0] + ev[1] >= ev[2] * (1 - 1e-9), name


def test_inertia_layout(model):
    # [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] of arm_link_7 in the YAML
    j = model.inertia[model.body_index("arm_link_7")]
    assert j[0, 0] == 0.000128775 and j[1, 1] == 0.000117421 and j[2, 2] == 0.000212282
    assert j[0, 1] == j[1, 0] == 9.56955e-06
    assert j[0, 2] == j[2, 0] == -6.95017e-06
    assert j[1, 2] == j[2, 1] == 5.56724e-06


def test_geometry_values(model):
    # Chapter 4.1: frame 1 turned by -90 deg about y0; Table 4.2 psi_7-8 of fingers 2-5.
    c, s = math.cos(-PI / 2), math.sin(-PI / 2)
    np.testing.assert_allclose(model.base_rotation, [[c, 0, s], [0, 1, 0], [-s, 0, c]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(model.mount_psi[1:], [PI / 36, 0.0, -PI / 60, -PI / 30], rtol=0, atol=1e-15)
    # thesis axes x1, y2, x3, y4, x5, z6, y7
    assert model.arm_axes == (0, 1, 0, 1, 0, 2, 1)
    np.testing.assert_array_equal(model.arm_lengths, [0.060, 0.050, 0.280, 0.060, 0.220, 0.040])
    np.testing.assert_array_equal(model.gravity, [0.0, 0.0, -9.81])


def thumb_bars(tr):
    """Crank, coupler, ground and rocker of the thumb four-bar, from the YAML
    mapping thumb_rotation: the coupler O9 F is fixed by the reference pose."""
    o8, o10, f = (np.array([number(x, "") for x in tr[k]]) for k in ("O8", "O10", "F"))
    psi78, psi710 = number(tr["reference"]["psi78"], ""), number(tr["reference"]["psi710"], "")
    o9 = o8 + tr["crank"] * np.array([math.cos(psi78), math.sin(psi78)])
    c, s = math.cos(psi710), math.sin(psi710)
    f_ref = o10 + np.array([c * f[0] - s * f[1], s * f[0] + c * f[1]])
    return tr["crank"], float(np.linalg.norm(f_ref - o9)), float(np.linalg.norm(o10 - o8)), float(np.linalg.norm(f))


def test_default_thumb_four_bar_is_grashof_crank_rocker(raw):
    # Crank 8.5 mm, coupler 25.3 mm, ground 22.8 mm, rocker 13.6 mm:
    # s + l = 33.8 <= p + q = 36.5 mm with the crank shortest, so the crank
    # turns fully and the four-bar assembles at every servo angle.
    crank, coupler, ground, rocker = thumb_bars(raw["thumb_rotation"])
    bars = sorted([crank, coupler, ground, rocker])
    assert bars[0] == crank
    assert bars[0] + bars[3] < bars[1] + bars[2]
    data = copy.deepcopy(raw)
    data["actuators"]["servos"]["thumb_rotation_joint"]["range"] = ["-pi", "pi"]
    build_model(data)  # accepted: no servo angle breaks this four-bar


# --------------------------------------------------------------------------- refusals


def test_refuses_negative_mass(raw):
    e = refused(raw, lambda d: d["bodies"]["arm_link_3"].__setitem__("mass", -0.1))
    assert e.key == "bodies.arm_link_3.mass" and "bodies.arm_link_3.mass" in str(e)


def test_refuses_zero_mass_of_finger_link(raw):
    e = refused(raw, lambda d: d["linkages"]["thumb"]["bodies"]["link_14"].__setitem__("mass", 0))
    assert e.key == "linkages.thumb.bodies.link_14.mass"


def test_refuses_inertia_not_positive_definite(raw):
    e = refused(raw, lambda d: d["bodies"]["arm_link_3"].__setitem__("inertia", [1e-6, 1e-6, 1e-6, 2e-6, 0, 0]))
    assert e.key == "bodies.arm_link_3.inertia" and "positive definite" in str(e)


def test_refuses_inertia_breaking_triangle_inequality(raw):
    e = refused(raw, lambda d: d["bodies"]["arm_link_3"].__setitem__("inertia", [1e-6, 1e-6, 5e-6, 0, 0, 0]))
    assert e.key == "bodies.arm_link_3.inertia" and "triangle" in str(e)


def test_refuses_unknown_keys(raw):
    e = refused(raw, lambda d: d["bodies"]["arm_link_3"].__setitem__("colour", "red"))
    assert e.key == "bodies.arm_link_3.colour" and "unknown" in str(e)
    e = refused(raw, lambda d: d.__setitem__("foo", 1))
    assert e.key == "foo" and "unknown" in str(e)
    e = refused(raw, lambda d: d["linkages"]["long"].__setitem__("rod_length", 0.03))
    assert e.key == "linkages.long.rod_length"


def test_refuses_missing_keys(raw):
    e = refused(raw, lambda d: d["arm"].pop("base_pitch"))
    assert e.key == "arm.base_pitch" and "missing" in str(e)
    e = refused(raw, lambda d: d["bodies"].pop("arm_link_5"))
    assert e.key == "bodies.arm_link_5"
    e = refused(raw, lambda d: d["arm"]["joints"][2].pop("length"))
    assert e.key == "arm.joints[2].length"


def test_refuses_linkage_that_cannot_assemble(raw):
    # rod 40 mm instead of 30: the slider-crank of fingers 2-5 breaks within the stroke
    e = refused(raw, lambda d: d["linkages"]["long"].__setitem__("rod", 0.040))
    assert e.key == "linkages" and "cannot assemble" in str(e) and "slider-crank" in str(e)
    # A moved far from O13 on the proximal phalanx
    e = refused(raw, lambda d: d["linkages"]["long"].__setitem__("A", [0.03, 0.03]))
    assert e.key == "linkages" and "cannot assemble" in str(e)


def test_refuses_usable_stroke_outside_actuator_stroke(raw):
    e = refused(raw, lambda d: d["linkages"]["long"].__setitem__("usable_stroke", [0.0, 0.030]))
    assert e.key == "linkages.long.usable_stroke" and "stroke" in str(e)
    e = refused(raw, lambda d: d["linkages"]["thumb"].__setitem__("usable_stroke", [-0.001, 0.019]))
    assert e.key == "linkages.thumb.usable_stroke"


def test_refuses_thumb_four_bar_not_assembling_over_servo_range(raw):
    # A 12 mm crank makes the four-bar non-Grashof (12 + 26.1 > 22.8 + 13.6 mm):
    # over the full turn of the servo O9 F cannot reach. (Widening the range of
    # the default 8.5 mm crank alone is accepted, see the Grashof test above.)
    data = copy.deepcopy(raw)
    data["thumb_rotation"]["crank"] = 0.012
    crank, coupler, ground, rocker = thumb_bars(data["thumb_rotation"])
    bars = sorted([crank, coupler, ground, rocker])
    assert bars[0] + bars[3] > bars[1] + bars[2]

    def mutate(d):
        d["thumb_rotation"]["crank"] = 0.012
        d["actuators"]["servos"]["thumb_rotation_joint"]["range"] = ["-pi", "pi"]

    e = refused(raw, mutate)
    assert e.key == "thumb_rotation" and "cannot assemble" in str(e)
    # the same crank within the default servo range is fine
    data = copy.deepcopy(raw)
    data["thumb_rotation"]["crank"] = 0.012
    build_model(data)


def test_refuses_non_number(raw):
    e = refused(raw, lambda d: d["bodies"]["arm_link_3"].__setitem__("mass", "abc"))
    assert e.key == "bodies.arm_link_3.mass" and "abc" in str(e)
    e = refused(raw, lambda d: d["arm"].__setitem__("base_pitch", "__import__('os')"))
    assert e.key == "arm.base_pitch"
    e = refused(raw, lambda d: d["arm"].__setitem__("base_pitch", True))
    assert e.key == "arm.base_pitch"
    e = refused(raw, lambda d: d["gravity"].__setitem__(2, ".inf"))
    assert e.key == "gravity[2]"
    e = refused(raw, lambda d: d["gravity"].__setitem__(2, float("inf")))
    assert e.key == "gravity[2]" and "finite" in str(e)
    e = refused(raw, lambda d: d["arm"].__setitem__("base_pitch", "pi/0"))
    assert e.key == "arm.base_pitch"
    # neither a number nor text: named with what it is (this path once raised UnboundLocalError)
    e = refused(raw, lambda d: d["arm"].__setitem__("base_pitch", [1, 2]))
    assert e.key == "arm.base_pitch" and str(e) == "arm.base_pitch: expected a number, got list [1, 2]"


def test_refuses_empty_interval(raw):
    e = refused(raw, lambda d: d["actuators"]["servos"]["arm_joint_4"].__setitem__("range", [1.0, -1.0]))
    assert e.key == "actuators.servos.arm_joint_4.range"


def test_accepts_pi_expressions(raw):
    data = copy.deepcopy(raw)
    data["actuators"]["servos"]["arm_joint_2"]["range"] = [0.0, "3*pi/4"]
    data["arm"]["base_pitch"] = "-(2*pi)/4"
    m = build_model(data)
    assert m.actuators[1].range[1] == 3 * PI / 4
    np.testing.assert_allclose(m.base_rotation, load_model().base_rotation, rtol=0, atol=1e-16)
    assert number("3*pi/4", "x") == 3 * PI / 4
    assert number("-5*pi/12", "x") == -5 * PI / 12


def test_load_model_missing_file(tmp_path):
    path = tmp_path / "missing_model.yaml"
    with pytest.raises(ConfigError, match="missing_model.yaml"):
        load_model(path)


def test_load_model_invalid_yaml(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("arm: {base_pitch: [\n")
    with pytest.raises(ConfigError, match="broken.yaml.*not valid YAML"):
        load_model(path)


def test_load_model_not_a_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_model(path)
