"""The URDF generated from the model shows exactly the robot the core computes.

Everything is checked against the parsed XML text with code of this file only
(its own elementary rotations and its own forward kinematics), never against
urdf.py's helpers, so that a URDF that RViz would draw wrongly fails here.
"""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from handarm_ros.core import kinematics, load_model, load_motion
from handarm_ros.core.rotations import rpy_from_matrix
from handarm_ros.core.urdf import rpy, urdf_xml

TOL = 1e-9  # URDF text is written at repr precision: far better than this


@pytest.fixture(scope="module")
def text(model):
    return urdf_xml(model)


@pytest.fixture(scope="module")
def root(text):
    return ET.fromstring(text)


# --------------------------------------------------------------------------- own maths


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def from_rpy(r, p, y):
    """URDF: fixed-axis roll about x, then pitch about y, then yaw about z."""
    return rz(y) @ ry(p) @ rx(r)


def about(axis, angle):
    """Rotation by angle about a unit axis (Rodrigues)."""
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * kx @ kx


def hom(r=None, p=None):
    t = np.eye(4)
    t[:3, :3] = np.eye(3) if r is None else r
    t[:3, 3] = np.zeros(3) if p is None else p
    return t


def floats(s):
    return [float(x) for x in s.split()]


def parse_origin(el):
    o = el.find("origin")
    if o is None:
        return hom()
    xyz = floats(o.get("xyz", "0 0 0"))
    r = floats(o.get("rpy", "0 0 0"))
    return hom(from_rpy(*r), np.array(xyz))


def parse_joints(root):
    out = []
    for j in root.findall("joint"):
        ax = j.find("axis")
        out.append({
            "name": j.get("name"), "type": j.get("type"),
            "parent": j.find("parent").get("link"), "child": j.find("child").get("link"),
            "origin": parse_origin(j),
            "axis": np.array(floats(ax.get("xyz"))) if ax is not None else np.array([1.0, 0.0, 0.0]),
            "limit": j.find("limit"),
        })
    return out


def urdf_fk(joints, values):
    """World transform of every link, and of every joint frame, at joint values."""
    by_parent = {}
    for j in joints:
        by_parent.setdefault(j["parent"], []).append(j)
    links = {"world": np.eye(4)}
    frames = {}
    todo = ["world"]
    while todo:
        p = todo.pop()
        for j in by_parent.get(p, []):
            f = links[p] @ j["origin"]
            q = values[j["name"]]
            if j["type"] in ("revolute", "continuous"):
                motion = hom(about(j["axis"], q))
            elif j["type"] == "prismatic":
                motion = hom(p=q * j["axis"] / np.linalg.norm(j["axis"]))
            elif j["type"] == "fixed":
                motion = np.eye(4)
            else:
                raise AssertionError(f"unexpected joint type {j['type']}")
            frames[j["name"]] = f
            links[j["child"]] = f @ motion
            todo.append(j["child"])
    return links, frames


def samples(model):
    """The thesis scenario at 9 times, and 6 random in-range control vectors."""
    mo = load_motion()
    t = np.linspace(mo.t_start, mo.t_end, 9)
    q, qd, qdd = mo.evaluate(t)
    rng = np.random.default_rng(20240611)
    lo = np.array([a.range[0] for a in model.actuators])
    hi = np.array([a.range[1] for a in model.actuators])
    lo[8:], hi[8:] = np.array([lk.usable_stroke for lk in model.linkages]).T
    qr = rng.uniform(lo, hi, (6, len(lo)))
    q = np.vstack([q, qr])
    z = np.zeros_like(q)
    return kinematics(model, q, np.vstack([qd, z[9:]]), np.vstack([qdd, z[9:]]))


# --------------------------------------------------------------------------- structure


def test_well_formed_and_deterministic(model, text):
    assert text.startswith('<?xml version="1.0"?>\n<!--')
    head = text[: text.index("-->")]
    assert model.source in head and "handarm_ros" in head
    assert "joints.csv" in head and "JointState" in head
    assert urdf_xml(model) == text
    assert "gazebo" not in text.lower()
    root = ET.fromstring(text)
    assert root.tag == "robot" and root.get("name") == "handarm"
    assert ET.fromstring(urdf_xml(model, name="other")).get("name") == "other"


def test_links_and_joints_form_a_tree_rooted_at_world(model, root):
    links = [ln.get("name") for ln in root.findall("link")]
    assert len(links) == 46 == len(set(links))
    assert links == ["world", *model.body_names]
    joints = parse_joints(root)
    names = [j["name"] for j in joints]
    assert names == [j.name for j in model.joints if not j.cut]
    assert len(names) == 45
    assert not any(j.cut for j in model.joints if j.name in names)
    assert {j.name for j in model.joints if j.cut} == {
        "thumb_rotation_joint_F", *(f"finger_{d}_joint_{p}" for d in range(1, 6) for p in "ABD")}
    children = [j["child"] for j in joints]
    assert sorted(children) == sorted(links[1:])  # every link but world is a child exactly once
    assert "world" not in children
    assert all(j["parent"] in links for j in joints)
    # reachable from world without revisiting: no cycles
    seen, todo = {"world"}, ["world"]
    while todo:
        p = todo.pop()
        for j in joints:
            if j["parent"] == p:
                assert j["child"] not in seen
                seen.add(j["child"])
                todo.append(j["child"])
    assert seen == set(links)
    # every body has a visual with a geometry
    for ln in root.findall("link")[1:]:
        assert ln.find("visual/geometry")[0].tag in ("box", "cylinder")


# --------------------------------------------------------------------------- poses


def test_urdf_forward_kinematics_reproduces_the_core(model, root):
    joints = parse_joints(root)
    k = samples(model)
    worst = 0.0
    for n in range(k.n):
        values = {name: k.jq[n, i] for i, name in enumerate(model.joint_names)}
        links, _ = urdf_fk(joints, values)
        for b, name in enumerate(model.body_names):
            t = links[name]
            worst = max(worst, np.abs(t[:3, :3] - k.R[n, b]).max(), np.abs(t[:3, 3] - k.origin[n, b]).max())
    assert worst < TOL, worst


def test_every_joint_sits_at_its_thesis_point(model, root):
    joints = {j["name"]: j for j in parse_joints(root)}
    k = samples(model)
    for n in range(k.n):
        values = {name: k.jq[n, i] for i, name in enumerate(model.joint_names)}
        links, frames = urdf_fk(list(joints.values()), values)
        for j in model.tree_joints:
            p = k.p[n, model.point_index(j.point)]
            frame = frames[j.name][:3, 3]
            child = links[model.body_names[j.child]][:3, 3]
            # the joint's moving side is at the point (its child's origin) ...
            assert np.abs(child - p).max() < TOL, (j.name, n)
            if j.prismatic:
                # ... and the joint frame is where that point is at zero stroke
                u = frames[j.name][:3, :3] @ joints[j.name]["axis"]
                assert np.abs(frame + values[j.name] * u - p).max() < TOL, (j.name, n)
            else:
                assert np.abs(frame - p).max() < TOL, (j.name, n)
    # named points, spot-checked: arm_joint_3 at O3, finger_2_joint_O14 at O14 of finger 2
    assert model.joints[model.joint_index("arm_joint_3")].point == "O3"
    assert model.joints[model.joint_index("finger_2_joint_O14")].point == "finger_2_O14"


# --------------------------------------------------------------------------- inertia and limits


def test_inertials_equal_the_model(model, root):
    total = 0.0
    for b, name in enumerate(model.body_names):
        (link,) = [ln for ln in root.findall("link") if ln.get("name") == name]
        inertial = link.find("inertial")
        o = inertial.find("origin")
        assert floats(o.get("xyz")) == model.com[b].tolist()
        assert floats(o.get("rpy")) == [0.0, 0.0, 0.0]
        m = float(inertial.find("mass").get("value"))
        assert m == model.mass[b]
        total += m
        i = inertial.find("inertia")
        tensor = np.array([[i.get("ixx"), i.get("ixy"), i.get("ixz")],
                           [i.get("ixy"), i.get("iyy"), i.get("iyz")],
                           [i.get("ixz"), i.get("iyz"), i.get("izz")]], dtype=float)
        assert np.array_equal(tensor, model.inertia[b]), name
    assert root.find("link[@name='world']/inertial") is None
    assert total == pytest.approx(model.mass.sum(), rel=1e-15)
    # the plate's products of inertia (config: Ixy, Ixz, Iyz = 9.56955e-06, -6.95017e-06, 5.56724e-06)
    plate = root.find("link[@name='arm_link_7']/inertial/inertia")
    assert [float(plate.get(k)) for k in ("ixy", "ixz", "iyz")] == [9.56955e-06, -6.95017e-06, 5.56724e-06]


def test_limits(model, root):
    joints = {j["name"]: j for j in parse_joints(root)}
    acts = {a.name: a for a in model.actuators}
    for name, j in joints.items():
        lim = j["limit"]
        if name in acts:
            a = acts[name]
            assert lim is not None
            assert [float(lim.get("lower")), float(lim.get("upper"))] == a.range.tolist()
            if a.kind == "servo":
                assert j["type"] == "revolute"
                assert float(lim.get("effort")) == a.params["stall_torque"] == 0.59
                assert float(lim.get("velocity")) == a.params["no_load_speed"] == 6.54
            else:
                assert j["type"] == "prismatic"
                assert float(lim.get("effort")) == a.params["stall_force"] == 96.0
                assert float(lim.get("velocity")) == a.params["nominal_speed"] == 0.015
        else:
            assert j["type"] == "continuous" and lim is None, name
    for d in range(1, 6):
        lim = joints[f"finger_{d}_actuator"]["limit"]
        assert (float(lim.get("lower")), float(lim.get("upper"))) == (0.0, 0.021)
    lim = joints["arm_joint_2"]["limit"]
    assert (float(lim.get("lower")), float(lim.get("upper"))) == (0.0, math.pi)
    lim = joints["thumb_rotation_joint"]["limit"]
    assert (float(lim.get("lower")), float(lim.get("upper"))) == (-math.pi / 4, 5 * math.pi / 36)
    assert sum(j["type"] == "revolute" for j in joints.values()) == 8
    assert sum(j["type"] == "prismatic" for j in joints.values()) == 5


# --------------------------------------------------------------------------- rpy


def random_rotations(n, rng):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def near_gimbal(rng, n=300):
    """Pitch at +-pi/2 exactly and within 1e-4 .. 1e-9 rad of it, any roll and yaw."""
    out = []
    for i in range(n):
        r, y = rng.uniform(-math.pi, math.pi, 2)
        delta = [0.0, 1e-9, 1e-8, 1e-7, 1e-6, 1.4e-6, 2e-6, 1e-5, 1e-4][i % 9]
        p = rng.choice([-1.0, 1.0]) * (math.pi / 2 - delta)
        out.append(from_rpy(r, p, y))
    return out


def test_core_rpy_round_trips_random_rotations_and_exact_gimbal_lock():
    rng = np.random.default_rng(7)
    rots = list(random_rotations(2000, rng))
    rots += [from_rpy(r, s * math.pi / 2, y) for s in (-1, 1) for r, y in rng.uniform(-3, 3, (50, 2))]
    rots += [ry(-math.pi / 2), ry(math.pi / 2), np.eye(3), rx(math.pi), rz(math.pi)]
    for r in rots:
        assert np.abs(from_rpy(*rpy_from_matrix(r)) - r).max() < 1e-14


def test_core_rpy_round_trips_near_gimbal_lock():
    rng = np.random.default_rng(8)
    worst = max(np.abs(from_rpy(*rpy_from_matrix(r)) - r).max() for r in near_gimbal(rng))
    assert worst < 1e-14, worst


def test_urdf_rpy_round_trips_everywhere():
    rng = np.random.default_rng(9)
    rots = list(random_rotations(2000, rng)) + near_gimbal(rng, 900)
    worst = max(np.abs(from_rpy(*rpy(r)) - r).max() for r in rots)
    assert worst < 1e-14, worst
    # the URDF writes exactly the core's decomposition
    m = load_model()
    for j in m.joints:
        assert rpy(j.frame) == rpy_from_matrix(j.frame)
