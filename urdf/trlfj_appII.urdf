<?xml version="1.0"?>
<!--
  TRLFJ open-loop validation arm of the thesis, app.II §AII.2 ("Fully specified
  open-loop TRLFJ test"). Horizontal plane (joint axes along z), direct drive (N = 1).

  Links: steel bars 0.5 m long, 0.01 m x 0.01 m cross-section, density 7800 kg/m^3:
    m = 0.5 * 1e-4 * 7800 = 0.39 kg, centre of mass at 0.25 m,
    izz = iyy = m (L^2 + a^2) / 12 = 0.39 (0.25 + 1e-4) / 12 = 8.12825e-3 kg m^2,
    ixx = m (a^2 + a^2) / 12 = 6.5e-6 kg m^2.
  Payload 0.2 kg with 0.001 kg m^2 at the tip of link 2 (a point-like body: ixx = iyy = 5e-4).
  Rotor inertias 0.001 kg m^2 each (flexarm:rotor, link side = motor side for N = 1).
  Stator (hub) inertias 0.0003 kg m^2: the elbow stator rides on link 1 at the elbow (merged
  into link 1 through a fixed joint); the shoulder stator sits on the fixed base and does not
  move. The thesis gives no hub or rotor masses; they are taken as zero.
  Joint stiffnesses k1 = k2 = 30 N m/rad, no damping, no friction.
-->
<robot name="trlfj_appII" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="0.39"/>
      <inertia ixx="6.5e-6" ixy="0" ixz="0" iyy="8.12825e-3" iyz="0" izz="8.12825e-3"/>
    </inertial>
  </link>
  <link name="elbow_stator">
    <inertial>
      <mass value="0"/>
      <inertia ixx="1.5e-4" ixy="0" ixz="0" iyy="1.5e-4" iyz="0" izz="3.0e-4"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="0.39"/>
      <inertia ixx="6.5e-6" ixy="0" ixz="0" iyy="8.12825e-3" iyz="0" izz="8.12825e-3"/>
    </inertial>
  </link>
  <link name="payload">
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="5e-4" ixy="0" ixz="0" iyy="5e-4" iyz="0" izz="1e-3"/>
    </inertial>
  </link>

  <joint name="shoulder" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <flexarm:compliance stiffness="30" damping="0"/>
    <flexarm:rotor inertia="0.001" gear_ratio="1"/>
  </joint>
  <joint name="elbow_stator_mount" type="fixed">
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="elbow_stator"/>
  </joint>
  <joint name="elbow" type="continuous">
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 0 1"/>
    <flexarm:compliance stiffness="30" damping="0"/>
    <flexarm:rotor inertia="0.001" gear_ratio="1"/>
  </joint>
  <joint name="payload_mount" type="fixed">
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <parent link="link2"/>
    <child link="payload"/>
  </joint>
</robot>
