<mujoco model="office1">
  <asset>
    <material name="mat_chair" rgba="0.2 0.2 0.6 1" />
    <material name="mat_distractor" rgba="0.4 0.45 0.5 1" />
    <material name="mat_distractor_2" rgba="0.35 0.3 0.3 1" />
    <material name="mat_distractor_3" rgba="0.05 0.75 0.2 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_table" rgba="0.7 0.55 0.35 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="4 3.5 0.1" pos="2 1.75 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 1.75 1" pos="0.05 1.75 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 1.75 1" pos="3.95 1.75 1" material="mat_wall" />
    <geom name="wall3" type="box" size="1.9 0.05 1" pos="2 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="1.9 0.05 1" pos="2 3.45 1" material="mat_wall" />
    <geom name="chair1" type="box" size="0.225 0.225 0.225" pos="2.2145 1.36951 0.225" material="mat_chair" />
    <geom name="table1" type="box" size="0.45 0.45 0.36" pos="3.37221 2.95 0.36" material="mat_table" />
    <geom name="table2" type="box" size="0.45 0.45 0.36" pos="1.57857 2.95 0.36" material="mat_table" />
    <geom name="table3" type="box" size="0.45 0.45 0.36" pos="1.62571 0.55 0.36" material="mat_table" />
    <geom name="distractor1" type="box" size="0.0446922 0.0612848 0.13012" pos="3.63011 3.08008 0.85012" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.111422 0.0608307 0.0959434" pos="1.88732 3.17231 0.815943" material="mat_distractor_2" />
    <geom name="distractor3" type="box" size="0.0840153 0.116661 0.114287" pos="1.50401 2.92469 0.834287" material="mat_distractor_3" />
    <site name="search_region" type="box" size="2 1.75 1" pos="2 1.75 1" rgba="0 0 0 0" />
    <body name="target" pos="1.82002 0.428356 0.87" euler="0 0 66.5638">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
