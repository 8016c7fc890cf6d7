<!--
  Scene A (Xie et al. 2019): the UR5e-like arm reaches a target past ONE obstacle.
  Start pose (keyframe "home"): tool down, end effector at about (0.288, 0.233, 0.235) m.
  Target (mocap body "target", a site: no collision) at (0.618, 0.333, 0.135) m, 0.36 m away.
  Obstacle 0 (mocap body, sphere r = 0.06 m) at (0.432, 0.277, 0.108) m, just below the
  straight segment start -> target: the segment passes 0.02 m from its surface (inside the
  default 0.03 m danger radius), so the end effector cannot take the straight line without
  entering the danger zone and the forearm and wrist sweep past it. The start and the target
  are both 0.14 m from its surface (outside the 0.08 m warning radius), so an episode starts
  in the approach subtask and ends in it.
  An earlier layout put the obstacle across the straight segment with the start and target
  inside the warning radius: PPO then learned to hover in the avoidance subtask (eq. 11 pays
  +R_max for P = Q) and never reached the target. The layout (target + obstacle centres) is
  set per episode through mocap_pos by the env; the positions written here are the default.
-->
<mujoco model="mjxreward_scene_a">
  <include file="arm.xml"/>
  <include file="common.xml"/>
  <worldbody>
    <body name="obstacle0" mocap="true" pos="0.432 0.277 0.108">
      <geom name="obstacle0" class="obstacle" size="0.06"/>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0 -1.6 2.3 -0.7 0 0"/>
  </keyframe>
</mujoco>
