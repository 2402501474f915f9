<mujoco model="office5">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_desk" rgba="0.55 0.4 0.25 1" />
    <material name="mat_distractor" rgba="0.95 0.85 0.05 1" />
    <material name="mat_distractor_2" rgba="0.55 0.5 0.45 1" />
    <material name="mat_distractor_3" rgba="0.6 0.6 0.55 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_shelf" rgba="0.45 0.3 0.2 1" />
    <material name="mat_table" rgba="0.7 0.55 0.35 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="4.2 4.6 0.1" pos="2.1 2.3 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 2.3 1" pos="0.05 2.3 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 2.3 1" pos="4.15 2.3 1" material="mat_wall" />
    <geom name="wall3" type="box" size="2 0.05 1" pos="2.1 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="2 0.05 1" pos="2.1 4.55 1" material="mat_wall" />
    <geom name="desk1" type="box" size="0.35 0.7 0.375" pos="0.45 3.51417 0.375" material="mat_desk" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="3.19776 3.03788 0.5" material="mat_cabinet" />
    <geom name="shelf1" type="box" size="0.5 0.175 0.9" pos="2.2213 2.69703 0.9" material="mat_shelf" />
    <geom name="table1" type="box" size="0.45 0.45 0.36" pos="1.92994 4.05 0.36" material="mat_table" />
    <geom name="cabinet2" type="box" size="0.25 0.25 0.5" pos="3.85 2.97206 0.5" material="mat_cabinet" />
    <geom name="cabinet3" type="box" size="0.25 0.25 0.5" pos="1.25748 0.35 0.5" material="mat_cabinet" />
    <geom name="distractor1" type="box" size="0.121271 0.0646876 0.0250944" pos="0.485141 3.24551 0.775094" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.10112 0.0688853 0.0522711" pos="3.10194 3.03893 1.05227" material="mat_distractor_2" />
    <geom name="distractor3" type="box" size="0.103646 0.0994529 0.0361871" pos="3.74163 3.11477 1.03619" material="mat_distractor_3" />
    <site name="search_region" type="box" size="2.1 2.3 1" pos="2.1 2.3 1" rgba="0 0 0 0" />
    <body name="target" pos="3.16132 2.34248 0.15" euler="0 0 -151.814">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
