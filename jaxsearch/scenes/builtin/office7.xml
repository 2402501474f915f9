<mujoco model="office7">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_chair" rgba="0.2 0.2 0.6 1" />
    <material name="mat_desk" rgba="0.55 0.4 0.25 1" />
    <material name="mat_distractor" rgba="0.4 0.45 0.5 1" />
    <material name="mat_distractor_2" rgba="0.95 0.85 0.05 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_shelf" rgba="0.45 0.3 0.2 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="4.8 4 0.1" pos="2.4 2 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 2 1" pos="0.05 2 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 2 1" pos="4.75 2 1" material="mat_wall" />
    <geom name="wall3" type="box" size="2.3 0.05 1" pos="2.4 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="2.3 0.05 1" pos="2.4 3.95 1" material="mat_wall" />
    <geom name="desk1" type="box" size="0.35 0.7 0.375" pos="4.35 2.11829 0.375" material="mat_desk" />
    <geom name="chair1" type="box" size="0.225 0.225 0.225" pos="3.52985 3.675 0.225" material="mat_chair" />
    <geom name="shelf1" type="box" size="0.175 0.5 0.9" pos="1.23805 1.26112 0.9" material="mat_shelf" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="1.19869 2.41518 0.5" material="mat_cabinet" />
    <geom name="shelf2" type="box" size="0.175 0.5 0.9" pos="1.7621 0.6 0.9" material="mat_shelf" />
    <geom name="distractor1" type="box" size="0.0932211 0.105603 0.0335972" pos="4.52029 2.66449 0.783597" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.119798 0.0891791 0.120831" pos="4.20671 2.07394 0.870831" material="mat_distractor_2" />
    <geom name="distractor3" type="box" size="0.123893 0.109439 0.0305734" pos="1.20571 2.3442 1.03057" material="mat_distractor" />
    <site name="search_region" type="box" size="2.4 2 1" pos="2.4 2 1" rgba="0 0 0 0" />
    <body name="target" pos="1.25801 1.38143 1.95" euler="0 0 86.628">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
