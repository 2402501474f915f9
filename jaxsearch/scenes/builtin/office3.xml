<mujoco model="office3">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_chair" rgba="0.2 0.2 0.6 1" />
    <material name="mat_desk" rgba="0.55 0.4 0.25 1" />
    <material name="mat_distractor" rgba="0.6 0.6 0.55 1" />
    <material name="mat_distractor_2" rgba="0.4 0.45 0.5 1" />
    <material name="mat_distractor_3" rgba="0.95 0.85 0.05 1" />
    <material name="mat_distractor_4" rgba="0.35 0.3 0.3 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_shelf" rgba="0.45 0.3 0.2 1" />
    <material name="mat_table" rgba="0.7 0.55 0.35 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="9 7 0.1" pos="4.5 3.5 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 3.5 1" pos="0.05 3.5 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 3.5 1" pos="8.95 3.5 1" material="mat_wall" />
    <geom name="wall3" type="box" size="4.4 0.05 1" pos="4.5 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="4.4 0.05 1" pos="4.5 6.95 1" material="mat_wall" />
    <geom name="wall5" type="box" size="0.05 2.28078 1" pos="4.35028 2.38078 1" material="mat_wall" />
    <geom name="wall6" type="box" size="0.05 0.619223 1" pos="4.35028 6.28078 1" material="mat_wall" />
    <geom name="table1" type="box" size="0.45 0.45 0.36" pos="7.17677 0.55 0.36" material="mat_table" />
    <geom name="shelf1" type="box" size="0.175 0.5 0.9" pos="0.275 1.82884 0.9" material="mat_shelf" />
    <geom name="chair1" type="box" size="0.225 0.225 0.225" pos="2.07395 6.675 0.225" material="mat_chair" />
    <geom name="chair2" type="box" size="0.225 0.225 0.225" pos="3.31834 3.30176 0.225" material="mat_chair" />
    <geom name="table2" type="box" size="0.45 0.45 0.36" pos="0.55 4.27013 0.36" material="mat_table" />
    <geom name="chair3" type="box" size="0.225 0.225 0.225" pos="6.70966 5.61125 0.225" material="mat_chair" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="6.88523 3.87817 0.5" material="mat_cabinet" />
    <geom name="chair4" type="box" size="0.225 0.225 0.225" pos="0.325 5.21355 0.225" material="mat_chair" />
    <geom name="cabinet2" type="box" size="0.25 0.25 0.5" pos="8.65 1.16612 0.5" material="mat_cabinet" />
    <geom name="desk1" type="box" size="0.35 0.7 0.375" pos="8.55 5.23342 0.375" material="mat_desk" />
    <geom name="distractor1" type="box" size="0.115443 0.106154 0.0744819" pos="6.88929 0.420407 0.794482" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.11125 0.0790904 0.0562028" pos="7.22283 0.758168 0.776203" material="mat_distractor" />
    <geom name="distractor3" type="box" size="0.0707603 0.0601715 0.0656562" pos="0.512254 3.95688 0.785656" material="mat_distractor_2" />
    <geom name="distractor4" type="box" size="0.0558722 0.0593867 0.0752396" pos="6.89718 3.77423 1.07524" material="mat_distractor_2" />
    <geom name="distractor5" type="box" size="0.0931078 0.109236 0.106695" pos="6.88889 3.96753 1.10669" material="mat_distractor" />
    <geom name="distractor6" type="box" size="0.0409311 0.11194 0.0857987" pos="8.72054 1.12759 1.0858" material="mat_distractor_2" />
    <geom name="distractor7" type="box" size="0.0774248 0.105958 0.0985511" pos="8.29819 5.01314 0.848551" material="mat_distractor_3" />
    <geom name="distractor8" type="box" size="0.10826 0.120052 0.0586897" pos="8.45577 5.71448 0.80869" material="mat_distractor_4" />
    <site name="search_region" type="box" size="4.5 3.5 1" pos="4.5 3.5 1" rgba="0 0 0 0" />
    <body name="target" pos="3.2943 3.23226 0.6" euler="0 0 -83.7764">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
