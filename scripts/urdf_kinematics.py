#!/usr/bin/env python3
"""Writes the kinematics of a URDF as a new, minimal URDF: link names, and per joint its name, type,
parent, child, origin, axis, limits and mimic coupling. Meshes, inertia, collision and dynamics are left out.

This is how the project's robot models in `retarget/` were written from the public descriptions' joint facts:

    python3 scripts/urdf_kinematics.py SOURCE.urdf OUT.urdf --name allegro_right \
        --source "dexsuite/dex-urdf robots/hands/allegro_hand/allegro_hand_right.urdf" --licence "..."

Only the standard library is used.
"""

import argparse
import xml.etree.ElementTree as ET


def attr(elem, name, default):
    if elem is None:
        return default
    value = elem.get(name)
    return default if value is None else " ".join(value.split())


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("source")
    p.add_argument("out")
    p.add_argument("--name", required=True, help="robot name of the written file")
    p.add_argument("--title", required=True, help="what the file describes, for its header")
    p.add_argument("--source-note", required=True, help="where the joint facts come from")
    p.add_argument("--licence", required=True, help="the upstream description's licence note")
    a = p.parse_args()
    root = ET.parse(a.source).getroot()
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- {a.title}, kinematics only, written by satdata for retargeting.",
        f"     Joint facts (names, parents, origins, axes, limits, mimic couplings) from {a.source_note}.",
        f"     {a.licence}",
        "     No meshes, inertia or collision geometry. -->",
        f'<robot name="{a.name}">',
    ]
    for link in root.findall("link"):
        lines.append(f'  <link name="{link.get("name")}"/>')
    for j in root.findall("joint"):
        kind = j.get("type")
        lines.append(f'  <joint name="{j.get("name")}" type="{kind}">')
        o = j.find("origin")
        lines.append(f'    <origin xyz="{attr(o, "xyz", "0 0 0")}" rpy="{attr(o, "rpy", "0 0 0")}"/>')
        lines.append(f'    <parent link="{j.find("parent").get("link")}"/>')
        lines.append(f'    <child link="{j.find("child").get("link")}"/>')
        if kind != "fixed":
            lines.append(f'    <axis xyz="{attr(j.find("axis"), "xyz", "1 0 0")}"/>')
            lim = j.find("limit")
            if lim is not None:
                lines.append(
                    f'    <limit lower="{attr(lim, "lower", "0")}" upper="{attr(lim, "upper", "0")}"'
                    f' effort="{attr(lim, "effort", "0")}" velocity="{attr(lim, "velocity", "0")}"/>'
                )
            m = j.find("mimic")
            if m is not None:
                lines.append(
                    f'    <mimic joint="{m.get("joint")}" multiplier="{attr(m, "multiplier", "1")}"'
                    f' offset="{attr(m, "offset", "0")}"/>'
                )
        lines.append("  </joint>")
    lines.append("</robot>")
    with open(a.out, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
