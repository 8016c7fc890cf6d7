<!--
  The workspace scene: the arm of scenes A and B with THREE obstacle slots whose number,
  centres and radii are drawn per episode (randomize="workspace", mjxreward.envs.workspace).
  Why one model with a fixed maximum rather than one file per obstacle count: a training
  batch mixes 1, 2 and 3 obstacles, and one vmapped program needs one observation size and
  one model. Unused slots are parked far below the floor with radius 0.
  The per-episode radii live in the data's userdata (nuserdata = 3), so Brax's
  AutoResetWrapper restores them with the physics, like the centres in mocap_pos. MJX
  contacts use the model's fixed geom sizes, so the obstacle geoms here do not take part in
  contacts (conaffinity 0): the env detects arm/obstacle collisions with its exact
  capsule/sphere distances at every physics substep instead. The floor collides as before.
  The sizes and positions written below are display defaults only (obstacle 0 as in scene A).
-->
<mujoco model="mjxreward_workspace">
  <include file="arm.xml"/>
  <include file="common.xml"/>
  <size nuserdata="3"/>
  <worldbody>
    <body name="obstacle0" mocap="true" pos="0.432 0.277 0.108">
      <geom name="obstacle0" class="obstacle" size="0.06" conaffinity="0"/>
    </body>
    <body name="obstacle1" mocap="true" pos="0 0 -10">
      <geom name="obstacle1" class="obstacle" size="0.05" conaffinity="0"/>
    </body>
    <body name="obstacle2" mocap="true" pos="0 0 -10">
      <geom name="obstacle2" class="obstacle" size="0.05" conaffinity="0"/>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0 -1.6 2.3 -0.7 0 0"/>
  </keyframe>
</mujoco>
