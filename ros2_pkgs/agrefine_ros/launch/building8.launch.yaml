# The 8-room building: five subsystem nodes, the coordinator, the simulator, a recorder.
#   agrefine launch config/building8.launch.yaml [problem:=...] [--run-dir D]
#   ros2 launch agrefine_ros building8.launch.yaml [namespace:=/west] (on a full ROS 2 install)
# (config/building8.launch.yaml of the checkout links to this file, which the package installs
# into share/agrefine_ros/launch/.)
# Verdict: `agrefine launch` exits with the coordinator's status (0 iff the plan was
# satisfied, see the exit-status table of the README; `on_exit: shutdown` stops the rest).
# `ros2 launch` exits 0 whatever that status (launch 3.4); there, read <run_dir>/summary.json
# or the latched topic <namespace>/agrefine/coordinator/verdict. Other nodes may exit (or be
# killed) without ending the run.
#   agrefine launch ... scenario:=corners seed:=3 rate:=3600.0
# Every topic is relative: namespace:=/west puts the whole graph (its /clock included, by
# the remap) under /west, so several graphs share one ROS domain.
# Every message a node acts on is signed (agrefine.trust.signing): keystore:=DIR uses the keystore
# made by `agrefine keys init DIR --problem FILE`; left empty, `agrefine launch` makes a
# fresh one in <run dir>/keystore for this run.
launch:
- arg: {name: problem, default: $(find-pkg-share agrefine_ros)/config/building8.yaml}
- arg: {name: scenario, default: random, description: "disturbance: random|corners|switching|low|high|file:PATH"}
- arg: {name: seed, default: "0", description: seed of the disturbance and the initial state}
- arg: {name: rate, default: "7200.0", description: sim seconds per wall second}
- arg: {name: plot, default: "true", description: the coordinator draws trajectory.png after the verdict}
- arg: {name: namespace, default: "", description: namespace of every node and topic (e.g. /west)}
- arg: {name: run_dir, default: "", description: "run directory of every node (empty: $AGREFINE_RUN_DIR, else $ROS_HOME/agrefine/<start>-<pgid>)"}
- arg: {name: keystore, default: "", description: "keystore directory (empty: a fresh one in the run directory)"}
- node:
    pkg: agrefine_ros
    exec: recorder_node
    name: recorder
    namespace: $(var namespace)
    param: [{name: run_dir, value: $(var run_dir)}]
    remap: [{from: /clock, to: clock}]
- node: {pkg: agrefine_ros, exec: subsystem_node, name: S1, namespace: $(var namespace), remap: [{from: /clock, to: clock}], param: [{name: problem, value: $(var problem)}, {name: subsystem, value: S1}, {name: run_dir, value: $(var run_dir)}, {name: use_sim_time, value: true}, {name: keystore, value: $(var keystore)}]}
- node: {pkg: agrefine_ros, exec: subsystem_node, name: S2, namespace: $(var namespace), remap: [{from: /clock, to: clock}], param: [{name: problem, value: $(var problem)}, {name: subsystem, value: S2}, {name: run_dir, value: $(var run_dir)}, {name: use_sim_time, value: true}, {name: keystore, value: $(var keystore)}]}
- node: {pkg: agrefine_ros, exec: subsystem_node, name: S3, namespace: $(var namespace), remap: [{from: /clock, to: clock}], param: [{name: problem, value: $(var problem)}, {name: subsystem, value: S3}, {name: run_dir, value: $(var run_dir)}, {name: use_sim_time, value: true}, {name: keystore, value: $(var keystore)}]}
- node: {pkg: agrefine_ros, exec: subsystem_node, name: S4, namespace: $(var namespace), remap: [{from: /clock, to: clock}], param: [{name: problem, value: $(var problem)}, {name: subsystem, value: S4}, {name: run_dir, value: $(var run_dir)}, {name: use_sim_time, value: true}, {name: keystore, value: $(var keystore)}]}
- node: {pkg: agrefine_ros, exec: subsystem_node, name: S5, namespace: $(var namespace), remap: [{from: /clock, to: clock}], param: [{name: problem, value: $(var problem)}, {name: subsystem, value: S5}, {name: run_dir, value: $(var run_dir)}, {name: use_sim_time, value: true}, {name: keystore, value: $(var keystore)}]}
- node:
    pkg: agrefine_ros
    exec: simulator_node
    name: simulator
    namespace: $(var namespace)
    remap: [{from: /clock, to: clock}]
    param:
    - {name: problem, value: $(var problem)}
    - {name: scenario, value: $(var scenario)}
    - {name: seed, value: $(var seed)}
    - {name: rate, value: $(var rate)}
    - {name: run_dir, value: $(var run_dir)}
    - {name: keystore, value: $(var keystore)}
- node:
    pkg: agrefine_ros
    exec: coordinator_node
    name: coordinator
    namespace: $(var namespace)
    remap: [{from: /clock, to: clock}]
    # wait_for_node: start the loop only once the recorder subscribed to its topics.
    param: [{name: problem, value: $(var problem)}, {name: wait_for_node, value: recorder}, {name: run_dir, value: $(var run_dir)}, {name: plot, value: $(var plot)},
            {name: rate, value: $(var rate)}, {name: keystore, value: $(var keystore)}]
    on_exit: shutdown
