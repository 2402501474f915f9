<mujoco model="office2">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_desk" rgba="0.55 0.4 0.25 1" />
    <material name="mat_distractor" rgba="0.55 0.5 0.45 1" />
    <material name="mat_distractor_2" rgba="0.35 0.3 0.3 1" />
    <material name="mat_distractor_3" rgba="0.95 0.85 0.05 1" />
    <material name="mat_distractor_4" rgba="0.6 0.6 0.55 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="6 5 0.1" pos="3 2.5 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 2.5 1" pos="0.05 2.5 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 2.5 1" pos="5.95 2.5 1" material="mat_wall" />
    <geom name="wall3" type="box" size="2.9 0.05 1" pos="3 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="2.9 0.05 1" pos="3 4.95 1" material="mat_wall" />
    <geom name="wall5" type="box" size="0.05 1.48678 1" pos="2.93239 1.58678 1" material="mat_wall" />
    <geom name="wall6" type="box" size="0.05 0.413216 1" pos="2.93239 4.48678 1" material="mat_wall" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="5.65 3.94798 0.5" material="mat_cabinet" />
    <geom name="cabinet2" type="box" size="0.25 0.25 0.5" pos="3.68017 1.24584 0.5" material="mat_cabinet" />
    <geom name="cabinet3" type="box" size="0.25 0.25 0.5" pos="2.36557 0.35 0.5" material="mat_cabinet" />
    <geom name="desk1" type="box" size="0.7 0.35 0.375" pos="1.88638 1.7153 0.375" material="mat_desk" />
    <geom name="cabinet4" type="box" size="0.25 0.25 0.5" pos="0.355457 4.65 0.5" material="mat_cabinet" />
    <geom name="desk2" type="box" size="0.35 0.7 0.375" pos="0.629087 0.8 0.375" material="mat_desk" />
    <geom name="distractor1" type="box" size="0.0845536 0.0937629 0.0519374" pos="3.81752 1.14645 1.05194" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.0943936 0.0930487 0.0506252" pos="3.58582 1.16942 1.05063" material="mat_distractor_2" />
    <geom name="distractor3" type="box" size="0.0547285 0.0814697 0.0525798" pos="2.47487 0.314726 1.05258" material="mat_distractor_3" />
    <geom name="distractor4" type="box" size="0.0858738 0.0964526 0.052259" pos="2.28839 0.295225 1.05226" material="mat_distractor_4" />
    <site name="search_region" type="box" size="3 2.5 1" pos="3 2.5 1" rgba="0 0 0 0" />
    <body name="target" pos="3.6622 2.221 0.15" euler="0 0 77.2256">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
