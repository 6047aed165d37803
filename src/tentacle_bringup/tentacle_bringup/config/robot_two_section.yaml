# The default robot (PHYSICS.md): one description read by rod_sim, tentacle_driver and
# pdc_controller, so they cannot disagree. Units SI. Pass another file with
#   --ros-args -p robot_file:=/path/robot.yaml      (or --params-file /path/robot.yaml)
# The two-section robot: cables attached at the mid station and at the tip. The mid motor's
# reflected inertia at L/2 changes the modes completely (PHYSICS.md).
/**:
  ros__parameters:
    robot:
      sample_rate: 1000.0          # sample and control rate [Hz]
      rod:
        length: 0.5                # L [m]
        bending_stiffness: 0.157   # EI [N m^2]: spring steel, 2.0 mm diameter
        mass_per_length: 0.10      # rhoA [kg/m]: rod plus cable guides
        damping_ratio: 0.005       # structural damping, modal damping ratio [-]
      stations:
        mid: 0.25                  # [m from the clamp]
        tip: 0.5                   # [m] (= L)
      cabled_stations: [mid, tip]  # both sections' cables attached
      encoder:
        counts_per_rev: 2000       # 500 lines, quadrature, on the motor shaft
      load_cell:
        range: 100.0               # +-[N]; the ADC saturates beyond
        counts_per_newton: 300.0   # ADC gain [counts/N]
        noise_rms: 0.02            # [N rms]
      actuators:
        mid_y:
          cable_offset: 0.02       # a [m]
          pulley_radius: 0.01      # b [m]
          gear_ratio: 20.0         # r [-]
          motor_inertia: 5.0e-6    # J [kg m^2]
          motor_friction: 2.0e-5   # B [N m s/rad]
          torque_constant: 0.06    # kt [N m/A]
          current_limit: 5.0       # [A] -> |tau_m| <= 0.3 N m
        mid_z:
          cable_offset: 0.02       # a [m]
          pulley_radius: 0.01      # b [m]
          gear_ratio: 20.0         # r [-]
          motor_inertia: 5.0e-6    # J [kg m^2]
          motor_friction: 2.0e-5   # B [N m s/rad]
          torque_constant: 0.06    # kt [N m/A]
          current_limit: 5.0       # [A] -> |tau_m| <= 0.3 N m
        tip_y:
          cable_offset: 0.02       # a [m]
          pulley_radius: 0.01      # b [m]
          gear_ratio: 20.0         # r [-]
          motor_inertia: 5.0e-6    # J [kg m^2]
          motor_friction: 2.0e-5   # B [N m s/rad]
          torque_constant: 0.06    # kt [N m/A]
          current_limit: 5.0       # [A] -> |tau_m| <= 0.3 N m
        tip_z:
          cable_offset: 0.02       # a [m]
          pulley_radius: 0.01      # b [m]
          gear_ratio: 20.0         # r [-]
          motor_inertia: 5.0e-6    # J [kg m^2]
          motor_friction: 2.0e-5   # B [N m s/rad]
          torque_constant: 0.06    # kt [N m/A]
          current_limit: 5.0       # [A] -> |tau_m| <= 0.3 N m
