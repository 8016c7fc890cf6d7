<!--
  Scene A (Xie et al. 2019): the UR5e-like arm reaches a target past ONE obstacle.
  Start pose (keyframe "home", tool down): end effector at (0.288, 0.233, 0.235) m.
  Target (mocap body "target" in common.xml, a site: no collision) at (0.618, 0.333,
  0.135) m, 0.36 m from the start, out and down.
  Obstacle 0 (mocap body, sphere r = 0.06 m) at (0.453, 0.283, 0.14) m: the straight
  segment start -> target cuts 0.017 m into its top; the start and the target are 0.14 and
  0.11 m from its surface, the arm's links at least 0.08 m from it at both ends, so the
  arm can pass over it (tested: tests/test_env.py drives a scripted path over it).
  The env sets the layout (target + obstacle centres) per episode through mocap_pos; the
  positions written here are the default layout.
-->
<mujoco model="mjxreward_scene_a">
  <include file="arm.xml"/>
  <include file="common.xml"/>
  <worldbody>
    <body name="obstacle0" mocap="true" pos="0.453 0.283 0.14">
      <geom name="obstacle0" class="obstacle" size="0.06"/>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0 -1.6 2.3 -0.7 0 0"/>
  </keyframe>
</mujoco>
