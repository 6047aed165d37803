# The paper's experiment (Figures 5 and 6) on the simulated robot: node parameters for
# `tentacle demo` and for launch/tentacle_sim.launch.py, which both read this file (the robot
# itself is robot.yaml). Units SI; angles in the sequencer in degrees as its parameter names say.
# The demo overrides gains.tip_y.kc per run (0 and 6 b/r = 3e-3 m) and, for lockstep, clock_mode
# and use_sim_time.
/**/rod_sim:
  ros__parameters:
    clock_mode: lockstep        # realtime | lockstep (deterministic: the demo's default)
    seed: 1
/**/tentacle_driver:
  ros__parameters:
    backend: sim
    joints: [tip_y]
    enable_on_start: true       # the demo enables; a real rig should start disabled
    command_timeout: 0.02       # [s] watchdog
/**/pdc_controller:
  ros__parameters:
    joints: [tip_y]
    # the paper's gains in our units (PHYSICS.md): kp [N m/rad], kd [N m s/rad], kc [m]
    gains.tip_y.kp: 0.38
    gains.tip_y.kd: 0.04
    gains.tip_y.kc: 0.003       # 6 b/r
/**/setpoint_sequencer:
  ros__parameters:
    joint: tip_y
    steps_deg: [10.0, 20.0, 0.0]  # Figure 5: 0 -> 10 -> 20 -> 0 degrees
    dwell: 4.0                  # [s] per step
    start_delay: 0.5            # [s]
    repeat: 1
    at_end: exit
/**/tentacle_record:
  ros__parameters: {}
