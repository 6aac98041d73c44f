"""Generated URDFs for articulated objects (drawer cabinet, hinged door, box with lid, button).

All geometry is boxes, so collision equals visual and normals are analytic. Links of one body do not
collide with each other (PyBullet's default without URDF_USE_SELF_COLLISION), which lets a drawer
slide inside a solid carcass. Sizes are rounded to 0.1 mm so that the URDF cache stays small.
"""

from __future__ import annotations

from . import assets


def _boxes(parts) -> str:
    out = []
    for size, xyz in parts:
        s = " ".join(f"{2 * h:.4f}" for h in size)
        o = " ".join(f"{v:.4f}" for v in xyz)
        geo = f'<origin xyz="{o}"/><geometry><box size="{s}"/></geometry>'
        out.append(f"<visual>{geo}</visual><collision>{geo}</collision>")
    return "".join(out)


def link(name, parts, mass=0.0) -> str:
    inertial = (f'<inertial><mass value="{mass:.4f}"/>'
                f'<inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>')
    return f'<link name="{name}">{inertial}{_boxes(parts)}</link>'


def joint(name, kind, parent, child, xyz, axis, lower, upper, damping=0.5, friction=0.05) -> str:
    o = " ".join(f"{v:.4f}" for v in xyz)
    a = " ".join(f"{v:g}" for v in axis)
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{o}"/><axis xyz="{a}"/>'
            f'<limit lower="{lower:.4f}" upper="{upper:.4f}" effort="100" velocity="2"/>'
            f'<dynamics damping="{damping}" friction="{friction}"/></joint>')


def write(name, links, joints) -> str:
    text = f'<?xml version="1.0"?><robot name="{name}">{"".join(links)}{"".join(joints)}</robot>'
    return assets.write_text(".urdf", text)


def drawer_cabinet(w, d, h, travel) -> str:
    """Carcass (base link) with a drawer opening towards -x; the handle bar is parallel to y."""
    carcass = link("carcass", [((d / 2, w / 2, h / 2), (0, 0, h / 2))])
    fw, fh = w / 2 - 0.01, h / 2 - 0.012
    drawer = link("drawer", [((d / 2 - 0.01, fw - 0.005, fh - 0.005), (d / 2 - 0.005, 0, 0)),
                             ((0.006, fw, fh), (-0.006, 0, 0)),                  # front panel
                             ((0.008, 0.012, 0.008), (-0.03, 0.05, fh - 0.02)),  # handle posts
                             ((0.008, 0.012, 0.008), (-0.03, -0.05, fh - 0.02)),
                             ((0.007, 0.07, 0.007), (-0.045, 0, fh - 0.02))], mass=0.5)
    j = joint("drawer_joint", "prismatic", "carcass", "drawer", (-d / 2, 0, h / 2), (-1, 0, 0), 0, travel)
    return write("drawer_cabinet", [carcass, drawer], [j])


def hinged_door(w, d, h) -> str:
    """A microwave-like box with a door on its -x face, hinged about z at its -y edge.

    The door's handle is a vertical post near the free edge whose top sticks out above the box.
    """
    body = link("body", [((d / 2, w / 2, h / 2), (0, 0, h / 2))])
    door = link("door", [((0.008, w / 2, h / 2), (-0.008, w / 2, 0)),
                         ((0.012, 0.008, 0.008), (-0.028, w - 0.03, h / 2 - 0.03)),
                         ((0.007, 0.007, 0.035), (-0.045, w - 0.03, h / 2 - 0.005))], mass=0.3)
    j = joint("door_joint", "revolute", "body", "door", (-d / 2, -w / 2, h / 2), (0, 0, 1), 0, 1.9)
    return write("microwave", [body, door], [j])


def box_with_lid(w, d, h, lid_t=0.008) -> str:
    """A closed box whose lid is hinged about y at its +x (far) top edge; angle 0 = closed."""
    body = link("body", [((d / 2, w / 2, h / 2), (0, 0, h / 2))])
    lid = link("lid", [((d / 2, w / 2, lid_t / 2), (-d / 2, 0, lid_t / 2)),
                       ((0.007, w / 3, 0.007), (-d - 0.012, 0, 0.012))], mass=0.2)
    j = joint("lid_joint", "revolute", "body", "lid", (d / 2, 0, h), (0, 1, 0), 0, 2.0, damping=0.2)
    return write("box_with_lid", [body, lid], [j])


def button(size, travel=0.015) -> str:
    base = link("base", [((size, size, 0.01), (0, 0, 0.01))])
    cap = link("cap", [((size * 0.6, size * 0.6, 0.01), (0, 0, 0.01))], mass=0.05)
    j = joint("button_joint", "prismatic", "base", "cap", (0, 0, 0.02), (0, 0, 1), -travel, 0,
              damping=1.0, friction=0.0)
    return write("button", [base, cap], [j])
