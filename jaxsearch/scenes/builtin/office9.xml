<mujoco model="office9">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_desk" rgba="0.55 0.4 0.25 1" />
    <material name="mat_distractor" rgba="0.4 0.45 0.5 1" />
    <material name="mat_distractor_2" rgba="0.95 0.3 0.75 1" />
    <material name="mat_distractor_3" rgba="0.05 0.75 0.2 1" />
    <material name="mat_distractor_4" rgba="0.6 0.6 0.55 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_shelf" rgba="0.45 0.3 0.2 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" pos="2.5 2.5 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 2.5 1" pos="0.05 2.5 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 2.5 1" pos="4.95 2.5 1" material="mat_wall" />
    <geom name="wall3" type="box" size="2.4 0.05 1" pos="2.5 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="2.4 0.05 1" pos="2.5 4.95 1" material="mat_wall" />
    <geom name="wall5" type="box" size="0.05 1.4534 1" pos="2.91001 1.5534 1" material="mat_wall" />
    <geom name="wall6" type="box" size="0.05 0.446596 1" pos="2.91001 4.4534 1" material="mat_wall" />
    <geom name="shelf1" type="box" size="0.175 0.5 0.9" pos="1.19238 2.12304 0.9" material="mat_shelf" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="1.34058 3.45192 0.5" material="mat_cabinet" />
    <geom name="cabinet2" type="box" size="0.25 0.25 0.5" pos="4.26695 0.35 0.5" material="mat_cabinet" />
    <geom name="desk1" type="box" size="0.7 0.35 0.375" pos="4.2 1.87114 0.375" material="mat_desk" />
    <geom name="cabinet3" type="box" size="0.25 0.25 0.5" pos="4.65 2.66496 0.5" material="mat_cabinet" />
    <geom name="cabinet4" type="box" size="0.25 0.25 0.5" pos="4.65 0.972453 0.5" material="mat_cabinet" />
    <geom name="desk2" type="box" size="0.7 0.35 0.375" pos="1.79152 1.13848 0.375" material="mat_desk" />
    <geom name="distractor1" type="box" size="0.0854797 0.0617096 0.0758734" pos="1.24484 3.54123 1.07587" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.109833 0.0406614 0.0285177" pos="4.76489 2.74241 1.02852" material="mat_distractor" />
    <geom name="distractor3" type="box" size="0.104336 0.111738 0.0625534" pos="4.72105 1.07767 1.06255" material="mat_distractor_2" />
    <geom name="distractor4" type="box" size="0.0831411 0.0452565 0.0337823" pos="4.52721 0.87766 1.03378" material="mat_distractor_3" />
    <geom name="distractor5" type="box" size="0.0836994 0.0421518 0.123566" pos="1.89872 0.905683 0.873566" material="mat_distractor_4" />
    <site name="search_region" type="box" size="2.5 2.5 1" pos="2.5 2.5 1" rgba="0 0 0 0" />
    <body name="target" pos="3.30161 4.39544 0.15" euler="0 0 -98.5634">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
