"""Generate ``models/r1_lite.urdf`` from the published R1-Lite figures.

The figures (joint origins, axes, limits, masses, inertias, mesh extents) come
from ``shared/reference/r1_lite_facts.yaml``; geometry is primitive boxes and
cylinders sized from ``link_extents``.  Both Drake and Pinocchio load the
output, so only URDF features both understand are used, plus Drake's
``drake:`` proximity extensions (which urdfdom ignores).

Choices not in the figures (documented in BUILD.md):

* ``torso_link3`` (chest + head) had no mesh: a chest box, a neck and a head box.
* Finger pads: each finger is a 50 x 8 x 22 mm pad whose inner face lies on the
  gripper's mid-plane when the finger joint is at 0, so the opening width is
  ``q1 - q2`` (0 .. 0.10 m).
* A ``*_gripper_tcp`` frame 65 mm along the gripper's +x (the pad centre) is
  the end-effector point used by IK and the policies.
* Every revolute / prismatic joint gets a transmission so Drake creates an
  actuator (effort limit from the figures); PD gains are set by the station.

Run: ``python models/generate_r1_lite.py [--facts PATH] [--out PATH]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from xml.sax.saxutils import quoteattr

import yaml

HERE = Path(__file__).resolve().parent
DEFAULT_FACTS = HERE.parent.parent / "shared" / "reference" / "r1_lite_facts.yaml"

TCP_OFFSET_X = 0.065          # gripper link +x to the finger-pad centre
PAD_SIZE = (0.050, 0.008, 0.022)
PAD_X0 = -0.002               # pad starts just behind the finger joint origin
FINGER_JOINT_Y = 0.013453     # from the figures: |y| of the finger joints

GREY = "0.55 0.57 0.6 1"
DARK = "0.15 0.15 0.17 1"
WHITE = "0.92 0.92 0.9 1"

# Links that get collision geometry (everything that can touch the world).
COLLIDING_PREFIXES = ("right_arm_link", "left_arm_link", "right_gripper",
                      "left_gripper", "torso_link", "base_link")


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _box_from_extents(ext) -> tuple[list[float], list[float]]:
    lo, hi = ext["min"], ext["max"]
    centre = [(a + b) / 2 for a, b in zip(lo, hi)]
    size = [max(b - a, 0.004) for a, b in zip(lo, hi)]
    return centre, size


def _geometry(kind: str, name: str, xyz, rpy, shape: str, colour: str | None,
              hydro: bool = False) -> str:
    material = ""
    if kind == "visual" and colour:
        material = f'<material name="{name}_mat"><color rgba="{colour}"/></material>'
    props = ""
    if kind == "collision":
        props = ("<drake:proximity_properties>"
                 + ("<drake:rigid_hydroelastic/>" if hydro else "")
                 + '<drake:mu_dynamic value="1.0"/><drake:mu_static value="1.1"/>'
                 "</drake:proximity_properties>")
    return (f'    <{kind} name="{name}"><origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'
            f"<geometry>{shape}</geometry>{material}{props}</{kind}>\n")


def _box(size) -> str:
    return f'<box size="{_fmt(size)}"/>'


def _inertial(link: dict) -> str:
    if not link or link.get("mass") is None:
        return ""
    ixx, iyy, izz = link["inertia_ixx_iyy_izz"]
    return (f'    <inertial><origin xyz="{_fmt(link["com_xyz"])}" rpy="0 0 0"/>'
            f'<mass value="{link["mass"]:.9g}"/>'
            f'<inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" izz="{izz:.9g}"/>'
            "</inertial>\n")


def _colour_for(name: str) -> str:
    if "finger" in name or "wheel" in name or "camera" in name or "D405" in name:
        return DARK
    if "link" in name and ("arm" in name or "gripper" in name):
        return GREY
    return WHITE


def _link_geometry(name: str, extents: dict) -> str:
    out = ""
    colliding = name.startswith(COLLIDING_PREFIXES) and "finger" not in name
    if name == "torso_link3":
        parts = [("chest", [0.0, 0.0, 0.22], [0.20, 0.46, 0.44]),
                 ("neck", [0.0, 0.0, 0.48], [0.08, 0.08, 0.08]),
                 ("head", [-0.04, 0.0, 0.60], [0.16, 0.20, 0.16])]
        for part, xyz, size in parts:
            out += _geometry("visual", f"{name}_{part}", xyz, [0, 0, 0], _box(size), WHITE)
            out += _geometry("collision", f"{name}_{part}", xyz, [0, 0, 0], _box(size), None)
        return out
    if "finger" in name:
        sign = 1.0 if name.endswith("link1") else -1.0
        # Inner pad face on the gripper mid-plane at q = 0 (joint origin sits at
        # y = +-FINGER_JOINT_Y in the gripper frame).
        y = sign * (-FINGER_JOINT_Y + PAD_SIZE[1] / 2)
        xyz = [PAD_X0 + PAD_SIZE[0] / 2, y, 0.0]
        out += _geometry("visual", f"{name}_pad", xyz, [0, 0, 0], _box(PAD_SIZE), DARK)
        out += _geometry("collision", f"{name}_pad", xyz, [0, 0, 0], _box(PAD_SIZE), None,
                         hydro=True)
        return out
    if name.startswith("wheel_motor"):
        shape = '<cylinder radius="0.07" length="0.048"/>'
        return _geometry("visual", f"{name}_wheel", [0, 0, 0], [1.5708, 0, 0], shape, DARK)
    ext = extents.get(name)
    if not ext:
        return ""
    centre, size = _box_from_extents(ext)
    out += _geometry("visual", name, centre, [0, 0, 0], _box(size), _colour_for(name))
    if colliding:
        out += _geometry("collision", name, centre, [0, 0, 0], _box(size), None)
    return out


def _joint(name: str, j: dict) -> str:
    kind = j["type"]
    body = (f'  <joint name="{name}" type="{kind}">'
            f'<parent link="{j["parent"]}"/><child link="{j["child"]}"/>'
            f'<origin xyz="{_fmt(j["xyz"])}" rpy="{_fmt(j["rpy"])}"/>')
    if kind != "fixed":
        body += (f'<axis xyz="{_fmt(j["axis"])}"/>'
                 f'<limit lower="{j["lower"]:.9g}" upper="{j["upper"]:.9g}" '
                 f'effort="{j["effort"]:.9g}" velocity="{j["velocity"]:.9g}"/>')
    body += "</joint>\n"
    if kind != "fixed":
        body += (f'  <transmission name="{name}_tx"><type>transmission_interface/SimpleTransmission</type>'
                 f'<joint name="{name}"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>'
                 f'<actuator name="{name}_motor"><mechanicalReduction>1</mechanicalReduction></actuator>'
                 "</transmission>\n")
    return body


def generate(facts: dict) -> str:
    links, joints, extents = facts["links"], facts["joints"], facts["link_extents"]
    names = list(links)
    out = ['<?xml version="1.0"?>\n',
           "<!-- Generated by models/generate_r1_lite.py from the published R1-Lite figures."
           " Do not edit by hand. -->\n",
           '<robot name="r1_lite" xmlns:drake="http://drake.mit.edu">\n']
    for name in names:
        out.append(f'  <link name="{name}">\n')
        out.append(_inertial(links[name]))
        out.append(_link_geometry(name, extents))
        out.append("  </link>\n")
    for side in ("left", "right"):
        out.append(f'  <link name="{side}_gripper_tcp"/>\n')
    for name, j in joints.items():
        out.append(_joint(name, j))
    for side in ("left", "right"):
        out.append(f'  <joint name="{side}_gripper_tcp_joint" type="fixed">'
                   f'<parent link="{side}_gripper_link"/><child link="{side}_gripper_tcp"/>'
                   f'<origin xyz="{TCP_OFFSET_X} 0 0" rpy="0 0 0"/></joint>\n')
    out.append("</robot>\n")
    return "".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--facts", type=Path, default=DEFAULT_FACTS)
    parser.add_argument("--out", type=Path, default=HERE / "r1_lite.urdf")
    args = parser.parse_args(argv)
    facts = yaml.safe_load(args.facts.read_text())
    args.out.write_text(generate(facts))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
