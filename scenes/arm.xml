<!--
  A 6-DOF arm with the UR5e's published kinematics, masses, joint limits and torque limits,
  drawn with capsules/cylinders only (no meshes). Written for mjxreward; included by
  scene_a.xml and scene_b.xml (it holds the defaults, the arm bodies and the motors).

  Kinematics (UR5e DH): base height d1 = 0.1625, upper arm a2 = 0.425, forearm a3 = 0.3922,
  wrist offsets d4 = 0.1333 (net lateral: 0.138 - 0.131 + 0.1263), d5 = 0.0997, d6 = 0.0996 m.
  Zero pose: upper arm and forearm horizontal along +x; a positive shoulder_lift/elbow
  angle lowers the link (rotation about +y).
  Masses (kg): shoulder 3.761, upper arm 8.058, forearm 2.846, wrists 1.37 / 1.3 / 0.365;
  inertias are those of solid cylinders of the drawn size (no published tensors used).
  Joint limits: +-2 pi rad, elbow +-pi rad. Torque limits: 150, 150, 150, 28, 28, 28 N m.

  Gravity compensation: every moving body has gravcomp="1" and every joint
  actuatorgravcomp="true", so MuJoCo adds the exact gravity torque through the actuators
  (qfrc_actuator), and the joint's actuatorfrcrange clamps policy torque + compensation at
  the motor's limit, as a real arm controller's feed-forward term does.
  Damping (N m s / rad): 48 on the big joints, 9 on the wrists, so that a full motor
  torque settles at about pi rad/s, the UR5e's top joint speed; armature 0.1 kg m^2
  (reflected rotor inertia) on every joint.

  Collisions: only the capsules of class "arm_col" collide (contype 1, conaffinity 0):
  they never collide with each other, only with geoms of conaffinity 1 (the floor and the
  obstacles). Contacts are frictionless (condim 1): any contact ends the episode.
-->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="arm">
      <joint type="hinge" axis="0 1 0" damping="48" armature="0.1" limited="true"
             range="-6.2832 6.2832" actuatorgravcomp="true" actuatorfrclimited="true"
             actuatorfrcrange="-150 150"/>
      <geom contype="0" conaffinity="0" group="1" rgba="0.55 0.6 0.68 1" density="0"/>
      <motor ctrllimited="true" ctrlrange="-150 150" forcelimited="true" forcerange="-150 150" gear="1"/>
      <default class="wrist">
        <joint damping="9" actuatorfrcrange="-28 28"/>
        <motor ctrlrange="-28 28" forcerange="-28 28"/>
      </default>
      <default class="arm_col">
        <geom contype="1" conaffinity="0" condim="1" group="0" rgba="0.2 0.45 0.8 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="arm">
      <geom name="base" type="cylinder" size="0.075 0.05" pos="0 0 0.05" rgba="0.3 0.3 0.3 1"/>
      <body name="shoulder_link" pos="0 0 0.1625" gravcomp="1">
        <inertial pos="0 0 0" mass="3.761" diaginertia="0.01044 0.01044 0.00677"/>
        <joint name="shoulder_pan" axis="0 0 1"/>
        <geom name="shoulder" type="cylinder" size="0.06 0.075" pos="0 0 -0.04"/>
        <body name="upper_arm_link" pos="0 0.138 0" gravcomp="1">
          <inertial pos="0.2125 0 0" mass="8.058" diaginertia="0.0145 0.1285 0.1285"/>
          <joint name="shoulder_lift"/>
          <geom name="upper_arm_joint" type="cylinder" size="0.06 0.06" zaxis="0 1 0"/>
          <geom name="upper_arm" class="arm_col" type="capsule" size="0.054" fromto="0.06 0 0 0.425 0 0"/>
          <body name="forearm_link" pos="0.425 -0.131 0" gravcomp="1">
            <inertial pos="0.196 0 0" mass="2.846" diaginertia="0.00288 0.0379 0.0379"/>
            <joint name="elbow" range="-3.1416 3.1416"/>
            <geom name="forearm" class="arm_col" type="capsule" size="0.04" fromto="0 0 0 0.3922 0 0"/>
            <body name="wrist_1_link" pos="0.3922 0 0" gravcomp="1">
              <inertial pos="0 0.063 0" mass="1.37" diaginertia="0.00219 0.0011 0.00219"/>
              <joint name="wrist_1" class="wrist"/>
              <geom name="wrist_1" class="arm_col" type="capsule" size="0.038" fromto="0 0 0 0 0.1263 0"/>
              <body name="wrist_2_link" pos="0 0.1263 0" gravcomp="1">
                <inertial pos="0 0 -0.05" mass="1.3" diaginertia="0.0016 0.0016 0.00104"/>
                <joint name="wrist_2" class="wrist" axis="0 0 -1"/>
                <geom name="wrist_2" class="arm_col" type="capsule" size="0.038" fromto="0 0 0 0 0 -0.0997"/>
                <body name="wrist_3_link" pos="0 0 -0.0997" gravcomp="1">
                  <inertial pos="0 0.05 0" mass="0.365" diaginertia="0.000306 0.000224 0.000306"/>
                  <joint name="wrist_3" class="wrist"/>
                  <geom name="wrist_3" class="arm_col" type="capsule" size="0.032" fromto="0 0 0 0 0.0896 0"/>
                  <site name="ee" pos="0 0.0996 0" size="0.012" rgba="1 0.5 0 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_pan" joint="shoulder_pan" class="arm"/>
    <motor name="shoulder_lift" joint="shoulder_lift" class="arm"/>
    <motor name="elbow" joint="elbow" class="arm"/>
    <motor name="wrist_1" joint="wrist_1" class="wrist"/>
    <motor name="wrist_2" joint="wrist_2" class="wrist"/>
    <motor name="wrist_3" joint="wrist_3" class="wrist"/>
  </actuator>
</mujoco>
