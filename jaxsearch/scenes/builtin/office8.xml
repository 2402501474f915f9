<mujoco model="office8">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_chair" rgba="0.2 0.2 0.6 1" />
    <material name="mat_desk" rgba="0.55 0.4 0.25 1" />
    <material name="mat_distractor" rgba="0.95 0.85 0.05 1" />
    <material name="mat_distractor_2" rgba="0.35 0.3 0.3 1" />
    <material name="mat_distractor_3" rgba="0.55 0.5 0.45 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_shelf" rgba="0.45 0.3 0.2 1" />
    <material name="mat_table" rgba="0.7 0.55 0.35 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="5 4.5 0.1" pos="2.5 2.25 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 2.25 1" pos="0.05 2.25 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 2.25 1" pos="4.95 2.25 1" material="mat_wall" />
    <geom name="wall3" type="box" size="2.4 0.05 1" pos="2.5 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="2.4 0.05 1" pos="2.5 4.45 1" material="mat_wall" />
    <geom name="wall5" type="box" size="0.05 0.461301 1" pos="2.29993 0.561301 1" material="mat_wall" />
    <geom name="wall6" type="box" size="0.05 1.1887 1" pos="2.29993 3.2113 1" material="mat_wall" />
    <geom name="shelf1" type="box" size="0.5 0.175 0.9" pos="0.6 2.35482 0.9" material="mat_shelf" />
    <geom name="table1" type="box" size="0.45 0.45 0.36" pos="0.55 1.14918 0.36" material="mat_table" />
    <geom name="chair1" type="box" size="0.225 0.225 0.225" pos="4.675 1.16269 0.225" material="mat_chair" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="4.65 2.25622 0.5" material="mat_cabinet" />
    <geom name="desk1" type="box" size="0.7 0.35 0.375" pos="0.8 3.22023 0.375" material="mat_desk" />
    <geom name="distractor1" type="box" size="0.0824408 0.0650226 0.041498" pos="0.376314 0.910845 0.761498" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.0484503 0.0791348 0.108478" pos="4.78371 2.33472 1.10848" material="mat_distractor" />
    <geom name="distractor3" type="box" size="0.0942392 0.0703719 0.0671338" pos="0.589527 2.97476 0.817134" material="mat_distractor_2" />
    <geom name="distractor4" type="box" size="0.0719809 0.0684604 0.127193" pos="1.02435 2.96147 0.877193" material="mat_distractor_3" />
    <site name="search_region" type="box" size="2.5 2.25 1" pos="2.5 2.25 1" rgba="0 0 0 0" />
    <body name="target" pos="0.338752 2.33649 1.95" euler="0 0 -75.5927">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
