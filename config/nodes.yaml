# Parameters of the tail_buffet_ros nodes, with their defaults and allowed ranges.
#   ros2 run tail_buffet_ros plant_node --ros-args --params-file config/nodes.yaml
#   plant_node --ros-args --params-file config/nodes.yaml -p mode:=realtime   (pip install)
# A value outside its range stops the node with an error naming it (exit code 2).
# Topics (remappable with -r): /tail/sensors, /tail/voltage_cmd, /tail/monitor, /clock,
# /diagnostics; service /tail/control_enable (std_srvs/SetBool) of the controller, a managed
# (lifecycle) node: /tail/controller_node/change_state, get_state, transition_event.
# Written by `python -m tail_buffet_ros.nodes.parameters > config/nodes.yaml`; a test keeps it so.

plant_node:
  ros__parameters:
    # file holding the secret that signs samples and commands (only its owner may read it); none: messages unsigned, anyone on the domain can command
    auth_key_file: none
    # SCHED_FIFO priority of every thread of the node (DDS threads too); 0: the normal scheduler (also where the system refuses real-time scheduling: a warning says so); 0 <= value <= 99
    sched_priority: 0
    # CPUs the node's threads may run on (DDS threads too); []: any (also where the system refuses: a warning says so); 0 <= value <= 4095
    cpu_affinity: []
    # mlockall: no page of the node is swapped out or faulted in later (a warning where the system refuses)
    lock_memory: false
    # move the start-up objects out of Python's garbage collector (gc.freeze): its full passes over them stall the loop for milliseconds
    freeze_gc: false
    # period of /diagnostics; 0.05 <= value <= 60 (s)
    diagnostics_period_s: 1.0
    # diagnostics levels from what happened over this recent window; 0.1 <= value (s)
    health_window_s: 2.0
    # WARN once a fault rate (of the samples in the window) exceeds this; 0 <= value <= 1
    warn_fraction: 0.1
    # ERROR once a fault rate (of the samples in the window) exceeds this; 0 <= value <= 1
    error_fraction: 0.5
    # tail YAML path, or 'default' (packaged)
    tail_config: default
    # lockstep: wait for each command (deterministic); realtime: wall-clock rate; one of 'lockstep', 'realtime'
    mode: lockstep
    # buffet noise seed; -1: simulation.seed of the tail; -1 <= value
    seed: -1
    # twin tails: the seed of this fin's own noise, its buffet mixed with the stream of seed (shared by the fins) at the tail's simulation.fin_coherence; -1: one tail; -1 <= value
    fin_seed: -1
    # simulated seconds before the node stops; 0: run until stopped; 0 <= value (s)
    duration_s: 0.0
    # lockstep: longest wait for a command before going on with the held one; 0.001 <= value <= 60 (s)
    lockstep_timeout_s: 0.5
    # rate of /clock (plant time), at most the sample rate; 0: every sample. Each message costs the loop CPU time (a fifth of the plant's at 1 kHz on two slow cores, measured); 0 <= value (Hz)
    clock_rate_hz: 100.0
    # realtime: sleep until this long before each tick, then poll for it (a punctual tick for some CPU time); 0: sleep to the tick; 0 <= value <= 0.01 (s)
    tick_spin_s: 0.0
    # never apply a command answering a sample older than this many periods: zero voltages instead (and an ERROR); 1 <= value <= 1e+06
    command_hold_periods: 5
    # before the first sample, wait until a controller subscribes to the sensors
    wait_for_controller: false
    # before the first sample, wait until a recorder subscribes to every topic
    wait_for_recorder: false
    # wait after the subscribers appear, for the other connections to settle; 0 <= value <= 60 (s)
    start_delay_s: 0.5
    # start anyway after this long without the subscribers or the first answer; 0 <= value <= 3600 (s)
    start_timeout_s: 30.0

controller_node:
  ros__parameters:
    # file holding the secret that signs samples and commands (only its owner may read it); none: messages unsigned, anyone on the domain can command
    auth_key_file: none
    # SCHED_FIFO priority of every thread of the node (DDS threads too); 0: the normal scheduler (also where the system refuses real-time scheduling: a warning says so); 0 <= value <= 99
    sched_priority: 0
    # CPUs the node's threads may run on (DDS threads too); []: any (also where the system refuses: a warning says so); 0 <= value <= 4095
    cpu_affinity: []
    # mlockall: no page of the node is swapped out or faulted in later (a warning where the system refuses)
    lock_memory: false
    # move the start-up objects out of Python's garbage collector (gc.freeze): its full passes over them stall the loop for milliseconds
    freeze_gc: false
    # period of /diagnostics; 0.05 <= value <= 60 (s)
    diagnostics_period_s: 1.0
    # diagnostics levels from what happened over this recent window; 0.1 <= value (s)
    health_window_s: 2.0
    # WARN once a fault rate (of the samples in the window) exceeds this; 0 <= value <= 1
    warn_fraction: 0.1
    # ERROR once a fault rate (of the samples in the window) exceeds this; 0 <= value <= 1
    error_fraction: 0.5
    # tail YAML path, or 'default' (packaged)
    tail_config: default
    # output controller; config: control.controller of the tail. May be set while the node runs: a design from the cache, crossfaded in over switch_ramp_periods samples; one of 'config', 'suboptimal', 'sof', 'lqg', 'dlqg', 'rdlqg', 'off'
    controller: config
    # a controller changed at run time is crossfaded in over this many samples (both run, their states see the voltage commanded); 0: at once; 0 <= value <= 100000
    switch_ramp_periods: 50
    # configure and activate (lifecycle) as the node starts; false: wait in 'unconfigured' for a manager's change_state requests
    autostart: true
    # start with control on (else zero voltages until switched)
    enabled: false
    # switch control on at the first sample stamped at or after this plant time (deterministic in lockstep); -1: only through the service; -1 <= value (s)
    enable_at_s: -1.0
    # sample periods without sensor data before the voltages go to zero; 1 <= value <= 1e+06
    watchdog_periods: 50
    # a stamp up to this many periods ahead continues the timeline; any other re-synchronises once no sample has continued it for this many periods; 1 <= value <= 100000
    max_gap_periods: 10
    # offer the control switch control_enable (std_srvs/SetBool) in the node's namespace
    control_service: true
    # nodes (full names) allowed to call the control switch: a request from any other node (the client endpoint it came from says which) is refused; []: anyone
    control_callers: []
    # ramp the voltages in over this long (s, in answers at the sample rate) on every way back from zeros (watchdog, re-synchronisation, activation, switch-on); 0: no ramp; 0 <= value <= 10
    ramp_in_s: 0.15

recorder_node:
  ros__parameters:
    # MCAP file; with bag_directory: the bag folder to create
    output: tail_buffet.mcap
    # write a rosbag2 bag folder (the MCAP file and metadata.yaml)
    bag_directory: false
    # topics to record, relative ones in the node's namespace (subscribed as soon as they appear in the graph)
    topics: [sensors, voltage_cmd, monitor, /clock, /diagnostics]
    # reliable subscription queue depth; 1 <= value <= 1e+06
    depth: 1000
    # JSON object of strings stored as the MCAP metadata record 'tail_buffet_ros'
    metadata: '{}'
    # period of /diagnostics; 0.05 <= value <= 60 (s)
    diagnostics_period_s: 1.0
    # close the open MCAP chunk after this much log or wall time: what a killed recorder loses; 0.01 <= value <= 60 (s)
    chunk_period_s: 0.1
    # fsync the file at most this often (what power loss can lose on top); 0: never; 0 <= value <= 3600 (s)
    fsync_period_s: 1.0

foxglove_node:
  ros__parameters:
    # TCP port of the Foxglove WebSocket server; 0: any free one (logged); 0 <= value <= 65535
    port: 8765
    # namespaces whose suite topics are served (twin tails: [/left, /right]); []: the node's own
    namespaces: []
    # address the server listens on; 127.0.0.1: this machine only (0.0.0.0 exposes the suite's data to the network)
    host: 127.0.0.1
