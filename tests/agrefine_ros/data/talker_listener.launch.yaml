# Test launch file: the same format as `ros2 launch` YAML files.
launch:
- arg:
    name: expect
    default: "3"
- arg:
    name: code
    default: "0"
- node:
    pkg: agrefine_testnodes
    exec: talker
    name: talker
    param:
    - {name: topic, value: chatter}
    - {name: period, value: 0.05}
    output: screen
- node:
    pkg: agrefine_testnodes
    exec: listener
    name: listener
    param:
    - {name: topic, value: chatter}
    - {name: expect, value: $(var expect)}
    - {name: exit_code, value: $(var code)}
    on_exit: shutdown
