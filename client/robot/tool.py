"""The polishing tool on the iiwa's flange, and the arm's URDF with the tool attached.

``pybullet_data/kuka_iiwa/model.urdf`` (inside the pybullet wheel; nothing is downloaded) has
no flange or tool frame: :func:`urdf_with_tool` appends a tool link on the flange (z = 0.045 m
in link 7): a shaft ending in a sphere that is the only colliding part of the tool; the TCP is
the sphere's front point on the tool z axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["Tool", "urdf_with_tool"]


@dataclass(frozen=True)
class Tool:
    """The polishing tool on the flange: a shaft along the flange z axis ending in a sphere.

    Attributes
    ----------
    length : float
        Flange to the sphere's centre (m).
    tip_radius : float
        Sphere radius (m); the TCP is the sphere's front point, ``length + tip_radius``
        from the flange.
    shaft_radius : float
        Visual only (m).
    mass : float
        kg, at the shaft's middle.
    """

    length: float = 0.10
    tip_radius: float = 0.01
    shaft_radius: float = 0.02
    mass: float = 0.5

    @property
    def tcp(self) -> float:
        """Flange to TCP along z (m)."""
        return self.length + self.tip_radius


def urdf_with_tool(tool: Tool) -> str:
    """The pybullet_data iiwa URDF with absolute mesh paths and the tool link appended."""
    import pybullet_data

    root = Path(pybullet_data.getDataPath()) / "kuka_iiwa"
    text = (root / "model.urdf").read_text()
    text = text.replace('filename="meshes/', f'filename="{root}/meshes/')
    L, r, rs, m = tool.length, tool.tip_radius, tool.shaft_radius, tool.mass
    ixx = m * (3 * rs ** 2 + L ** 2) / 12
    link = f"""
  <link name="tool">
    <inertial><origin xyz="0 0 {L / 2}"/><mass value="{m}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{ixx}" iyz="0" izz="{m * rs ** 2 / 2}"/></inertial>
    <visual><origin xyz="0 0 {L / 2}"/><geometry><cylinder radius="{rs}" length="{L}"/></geometry></visual>
    <visual><origin xyz="0 0 {L}"/><geometry><sphere radius="{r}"/></geometry></visual>
    <collision><origin xyz="0 0 {L}"/><geometry><sphere radius="{r}"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="lbr_iiwa_link_7"/><child link="tool"/><origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
</robot>"""
    return text.replace("</robot>", link)
