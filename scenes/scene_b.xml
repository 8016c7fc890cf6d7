<!--
  Scene B (Xie et al. 2019): the same arm, start and target as scene A, and TWO interfering
  obstacles (spheres r = 0.05 m) on the straight segment start -> target: obstacle 0 at a
  third of the way, 0.04 m below the segment (cut 0.015 m deep), obstacle 1 at two thirds,
  0.04 m above it (cut 0.010 m deep); the gap between their surfaces is 0.02 m, too narrow
  for the wrist, so the arm must go over both (or round them on the -y side).
  The layout written here is the default layout.
-->
<mujoco model="mjxreward_scene_b">
  <include file="arm.xml"/>
  <include file="common.xml"/>
  <worldbody>
    <body name="obstacle0" mocap="true" pos="0.398 0.266 0.165">
      <geom name="obstacle0" class="obstacle" size="0.05"/>
    </body>
    <body name="obstacle1" mocap="true" pos="0.508 0.3 0.21">
      <geom name="obstacle1" class="obstacle" size="0.05"/>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0 -1.6 2.3 -0.7 0 0"/>
  </keyframe>
</mujoco>
