<!--
  Shared by scene_a.xml and scene_b.xml: solver options, floor, light, target marker.
  Solver: 1 Newton iteration, 4 line-search iterations, no warm start: contacts only
  occur on the step that ends an episode, so the solver never has to converge a grasp, and
  with 6 DOF one Newton step settles the joint limits. (MJX runs every iteration it is given
  under vmap: 2 iterations made scene B's physics 1.6x slower for no behaviour we use.)
  Timestep 0.01 s: the env default physics_dt (the env sets opt.timestep from physics_dt).
-->
<mujoco>
  <option timestep="0.01" integrator="implicitfast" iterations="1" ls_iterations="4">
    <flag warmstart="disable"/>
  </option>
  <default>
    <default class="obstacle">
      <geom type="sphere" contype="0" conaffinity="1" condim="1" rgba="0.85 0.2 0.2 1"/>
    </default>
  </default>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <worldbody>
    <light name="top" pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.05" contype="0" conaffinity="1" condim="1" rgba="0.75 0.75 0.72 1"/>
    <body name="target" mocap="true" pos="0.618 0.333 0.135">
      <site name="target" type="sphere" size="0.05" rgba="0.1 0.9 0.2 0.35"/>
    </body>
  </worldbody>
</mujoco>
