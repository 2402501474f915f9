<mujoco model="office4">
  <asset>
    <material name="mat_cabinet" rgba="0.6 0.6 0.65 1" />
    <material name="mat_chair" rgba="0.2 0.2 0.6 1" />
    <material name="mat_distractor" rgba="0.4 0.45 0.5 1" />
    <material name="mat_distractor_2" rgba="0.95 0.3 0.75 1" />
    <material name="mat_distractor_3" rgba="0.95 0.85 0.05 1" />
    <material name="mat_floor" rgba="0.6 0.6 0.6 1" />
    <material name="mat_shelf" rgba="0.45 0.3 0.2 1" />
    <material name="mat_table" rgba="0.7 0.55 0.35 1" />
    <material name="mat_wall" rgba="0.85 0.85 0.8 1" />
    <material name="mat_target" rgba="0.9 0.1 0.1 1" />
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="4 4 0.1" pos="2 2 0" material="mat_floor" />
    <geom name="wall1" type="box" size="0.05 2 1" pos="0.05 2 1" material="mat_wall" />
    <geom name="wall2" type="box" size="0.05 2 1" pos="3.95 2 1" material="mat_wall" />
    <geom name="wall3" type="box" size="1.9 0.05 1" pos="2 0.05 1" material="mat_wall" />
    <geom name="wall4" type="box" size="1.9 0.05 1" pos="2 3.95 1" material="mat_wall" />
    <geom name="table1" type="box" size="0.45 0.45 0.36" pos="3.06065 3.45 0.36" material="mat_table" />
    <geom name="table2" type="box" size="0.45 0.45 0.36" pos="1.61384 0.55 0.36" material="mat_table" />
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="2.58043 1.31122 0.5" material="mat_cabinet" />
    <geom name="cabinet2" type="box" size="0.25 0.25 0.5" pos="0.35 1.12921 0.5" material="mat_cabinet" />
    <geom name="shelf1" type="box" size="0.175 0.5 0.9" pos="0.275 2.96915 0.9" material="mat_shelf" />
    <geom name="chair1" type="box" size="0.225 0.225 0.225" pos="0.325 2.03222 0.225" material="mat_chair" />
    <geom name="distractor1" type="box" size="0.104773 0.109607 0.112745" pos="3.11921 3.46769 0.832745" material="mat_distractor" />
    <geom name="distractor2" type="box" size="0.0915535 0.103982 0.100871" pos="3.28035 3.125 0.820871" material="mat_distractor_2" />
    <geom name="distractor3" type="box" size="0.0832318 0.0964381 0.114942" pos="1.68367 0.267844 0.834942" material="mat_distractor_2" />
    <geom name="distractor4" type="box" size="0.088838 0.0885853 0.089772" pos="1.67796 0.757113 0.809772" material="mat_distractor_3" />
    <geom name="distractor5" type="box" size="0.0418377 0.0432388 0.057489" pos="2.53835 1.12014 1.05749" material="mat_distractor_3" />
    <geom name="distractor6" type="box" size="0.106217 0.0692869 0.0864537" pos="0.36985 1.03464 1.08645" material="mat_distractor" />
    <site name="search_region" type="box" size="2 2 1" pos="2 2 1" rgba="0 0 0 0" />
    <body name="target" pos="1.51242 1.8748 0.15" euler="0 0 99.6838">
      <geom name="target_box" type="box" size="0.15 0.15 0.15" material="mat_target" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
