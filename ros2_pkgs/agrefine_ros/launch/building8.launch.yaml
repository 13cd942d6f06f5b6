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
# A lasso plan (config/building8_comfort.yaml) runs until stopped (SIGINT/SIGTERM: final verdict
# over the steps so far, exit 0 if satisfied), or to steps:=N; the recorder splits its bag into
# files of max_bag_size bytes (bag_0.mcap, bag_1.mcap, ...), max_bag_files:=N keeps the last N.
# Every topic is relative: namespace:=/west puts the whole graph (its /clock included, by
# the remap) under /west, so several graphs share one ROS domain.
# Every message a node acts on is signed (agrefine.trust.signing): keystore:=DIR uses the keystore
# made by `agrefine keys init DIR --problem FILE`; left empty, `agrefine launch` makes a fresh one
# in <run dir>/keystore, and under `ros2 launch` the first node that signs makes one for the run
# in $ROS_HOME/agrefine/<start>-<pgid>/keystore (agrefine_ros.run_keys).
# The graph's arguments reach the nodes once: every node entry merges the first one's namespace,
# remap and parameters (the YAML anchor &graph, merged with <<); each node declares the
# parameters it uses and ignores the others (`agrefine node NAME --help`). (A global
# set_parameter would not do: `ros2 launch` passes it as `-p NAME:=VALUE`, which rcl refuses
# for an empty value such as run_dir's or keystore's default.)
launch:
- arg: {name: problem, default: $(find-pkg-share agrefine_ros)/config/building8.yaml}
- arg: {name: scenario, default: random, description: "disturbance: random|corners|switching|low|high|file:PATH"}
- arg: {name: seed, default: "0", description: seed of the disturbance and the initial state}
- arg: {name: rate, default: "7200.0", description: sim seconds per wall second}
- arg: {name: plot, default: "true", description: the coordinator draws trajectory.png after the verdict}
- arg: {name: steps, default: "", description: "the run's last plan step (empty: r of a finite plan; a lasso plan runs until stopped)"}
- arg: {name: max_bag_size, default: "67108864", description: "the recorder starts a new bag file at this size, bytes (0: one file)"}
- arg: {name: max_bag_duration, default: "0.0", description: "the recorder starts a new bag file after this many seconds (0: no limit)"}
- arg: {name: max_bag_files, default: "0", description: "the recorder deletes the oldest bag file beyond this many (0: keeps all)"}
- arg: {name: namespace, default: "", description: namespace of every node and topic (e.g. /west)}
- arg: {name: run_dir, default: "", description: "run directory of every node (empty: $AGREFINE_RUN_DIR, else $ROS_HOME/agrefine/<start>-<pgid>)"}
- arg: {name: keystore, default: "", description: "keystore directory (empty: a fresh one for the run)"}
- node:
    <<: &graph
      pkg: agrefine_ros
      namespace: $(var namespace)
      remap: [{from: /clock, to: clock}]
      param:
      - {name: problem, value: $(var problem)}
      - {name: run_dir, value: $(var run_dir)}
      - {name: keystore, value: $(var keystore)}
      - {name: rate, value: $(var rate)}
      - {name: scenario, value: $(var scenario)}
      - {name: seed, value: $(var seed)}
      - {name: plot, value: $(var plot)}
      - {name: steps, value: $(var steps)}
      - {name: max_bag_size, value: $(var max_bag_size)}
      - {name: max_bag_duration, value: $(var max_bag_duration)}
      - {name: max_bag_files, value: $(var max_bag_files)}
      - {name: wait_for_node, value: recorder}  # the coordinator starts the loop once the recorder subscribed
    exec: recorder_node
    name: recorder
- node: {<<: *graph, exec: subsystem_node, name: S1}
- node: {<<: *graph, exec: subsystem_node, name: S2}
- node: {<<: *graph, exec: subsystem_node, name: S3}
- node: {<<: *graph, exec: subsystem_node, name: S4}
- node: {<<: *graph, exec: subsystem_node, name: S5}
- node: {<<: *graph, exec: simulator_node, name: simulator}
- node: {<<: *graph, exec: coordinator_node, name: coordinator, on_exit: shutdown}
