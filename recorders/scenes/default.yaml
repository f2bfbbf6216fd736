# The paper's cell as cgtl_lr simulates it (the defaults of cgtl_lr.sim.config.SceneConfig,
# written out). Positions in metres in the UR3 base frame; the box stands on the floor,
# 0.30 m below the workbench that carries the robot and the bin.
objects: seen
num_objects: 8
bin: {center: [0.30, 0.0], inner_size: 0.28, wall_height: 0.06, wall_thickness: 0.01}
box: {center: [0.0, 0.70], floor_z: -0.30, yaw_deg: 0.0, rows: 2, columns: 4,
      compartment_size: 0.11, wall_height: 0.07, wall_thickness: 0.008}
box_offset: [0.0, 0.0]
noslip_iterations: 5  # MuJoCo noslip passes (0: off; README, "Objects lost on the way to p0")
camera: {heightmap_size: 224, heightmap_camera_height: 0.6, landing_size: 224,
         landing_camera_height: 1.1, landing_fovy_deg: 30.0, depth_noise_std: 0.0,
         burst_rate: 500.0, burst_duration: 1.2, burst_size: 160}
sensor: {force_noise_std: 0.004, torque_noise_std: 0.0002, force_bias: [0.35, -0.2, 1.1],
         torque_bias: [0.01, -0.015, 0.004], samples: 15}
gripper: {grip_force: 30.0, command_latency: 0.03, open_width: 0.085}
throw: {p0_radius: 0.22, p0_height: 0.14, release_distance: 0.18, elevation_deg: 31.0,
        wind_up_deg: 40.0, acceleration_fraction: 0.7, release_lead: 0.005,
        cruise_past_release: 0.015, follow_through: 0.10, max_speed: 4.0, landing_follow: true,
        centre_forward: beyond_reach}
drag: {enabled: true}
