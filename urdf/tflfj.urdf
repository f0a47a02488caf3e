<?xml version="1.0"?>
<!--
  TFLFJ: two flexible links on two flexible joints (thesis ch.6 and the app.II
  MATLAB listing). Horizontal plane (joint axes along z), direct drive (N = 1), no gravity.

  Links: steel strips 0.5 m long, 25 mm wide x 2 mm thick, density 8000 kg/m^3
  (rho A = 8000 * 0.025 * 0.002 = 0.4 kg/m, 0.2 kg per link). The 2 mm dimension lies in the
  plane of motion (the strip bends about its weak axis, I = 0.025 * 0.002^3 / 12 =
  1.667e-11 m^4): the only reading that gives the listed ~1.2 Hz first mode, and the one that
  keeps the strip stiff against gravity out of the plane. Young's modulus E = 202.6 GPa: the
  listing does not print E; 202.6 GPa is the value that fits its listed modal frequencies
  (thesis app.II; nominal steel, 200 GPa, gives them 0.6-0.9 % low), so EI = 3.377 N m^2.
  Two clamped-with-end-load assumed modes per link (shapes="clamped_mass"), as the listing.

  Elbow hub 0.5 kg (a point mass at the elbow, turning with link 2's root: the link's own
  <inertial>); payload 0.1 kg with 5e-4 kg m^2 at link 2's tip (a fixed link, riding the
  beam's tip with its deflection and slope). Rotors 0.01 kg m^2 each; joint springs
  k = 20 N m/rad; no damping, no friction. Link 1's own <inertial> is empty (the beam's mass
  is given by rho A, never in <inertial>).
-->
<robot name="tflfj" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <flexarm:flexible_link length="0.5" youngs_modulus="202.6e9" density="8000"
                           width="0.025" thickness="0.002" modes="2" shapes="clamped_mass"/>
  </link>
  <link name="link2">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <flexarm:flexible_link length="0.5" youngs_modulus="202.6e9" density="8000"
                           width="0.025" thickness="0.002" modes="2" shapes="clamped_mass"/>
  </link>
  <link name="payload">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="2.5e-4" ixy="0" ixz="0" iyy="2.5e-4" iyz="0" izz="5e-4"/>
    </inertial>
  </link>

  <joint name="shoulder" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <flexarm:compliance stiffness="20" damping="0"/>
    <flexarm:rotor inertia="0.01" gear_ratio="1"/>
  </joint>
  <joint name="elbow" type="continuous">
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 0 1"/>
    <flexarm:compliance stiffness="20" damping="0"/>
    <flexarm:rotor inertia="0.01" gear_ratio="1"/>
  </joint>
  <joint name="payload_mount" type="fixed">
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <parent link="link2"/>
    <child link="payload"/>
  </joint>
</robot>
