<mujoco model="office6">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_chair" rgba="0.2 0.2 0.6 1" />
    <material name="mat_distractor" rgba="0.55 0.5 0.45 1" />
    <material name="mat_distractor_2" rgba="0.95 0.3 0.75 1" />
    <material name="mat_distractor_3" rgba="0.05 0.75 0.2 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_table" rgba="0.7 0.55 0.35 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="4.5 4.5 0.1" pos="2.25 2.25 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 2.25 1" pos="0.05 2.25 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 2.25 1" pos="4.45 2.25 1" material="mat_wall" />
    <geom name="wall3" type="box" size="2.15 0.05 1" pos="2.25 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="2.15 0.05 1" pos="2.25 4.45 1" material="mat_wall" />
    <geom name="chair1" type="box" size="0.225 0.225 0.225" pos="3.08103 3.32867 0.225" material="mat_chair" />
    <geom name="table1" type="box" size="0.45 0.45 0.36" pos="1.79699 3.41418 0.36" material="mat_table" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="0.35 3.31571 0.5" material="mat_cabinet" />
    <geom name="chair2" type="box" size="0.225 0.225 0.225" pos="4.175 3.79764 0.225" material="mat_chair" />
    <geom name="cabinet2" type="box" size="0.25 0.25 0.5" pos="2.75489 0.882398 0.5" material="mat_cabinet" />
    <geom name="distractor1" type="box" size="0.118486 0.0487189 0.0470854" pos="1.47779 3.48631 0.767085" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.0628099 0.114186 0.0392889" pos="0.334469 3.36 1.03929" material="mat_distractor_2" />
    <geom name="distractor3" type="box" size="0.0606329 0.0452534 0.0399795" pos="2.65956 0.884464 1.03998" material="mat_distractor_3" />
    <site name="search_region" type="box" size="2.25 2.25 1" pos="2.25 2.25 1" rgba="0 0 0 0" />
    <body name="target" pos="2.32781 2.70809 0.15" euler="0 0 -18.3782">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
