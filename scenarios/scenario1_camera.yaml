# Scenario 1 (calm, σ = (2.7, 2.7, 1.2, 0.02), N = 50) with a downward camera on the drone that sees a
# fiducial on the pad (drone.target_sensor).
name: scenario1_camera
seed: 1                        # every random draw of the run derives from it
origin: {lat: 42.2936, lon: -83.7166, alt: 250.0}
aircraft:                       # truth: only the aircraft simulator and the judge read it
  x0: 500.0                     # m, mission frame (x north, y east, z up)
  y0: 0.0
  z0: 100.0
  psi0: 1.5707963               # rad, from north towards east
  speed: 24.0                   # m/s
  radius: 500.0                 # m, signed: > 0 turns right (clockwise from above)
  pad_offset: 4.0               # z_l, m
  pad_radius: 3.0               # m
  footprint_radius: 15.0        # m
history:                        # the broadcasts before comms loss
  t_start: 0.0                  # s
  t_comms_loss: 130.0           # s; nothing is received after it
  samples: 50                   # N, evenly spaced on [t_start, t_comms_loss]
  noise_std: {x: 2.7, y: 2.7, z: 1.2, psi: 0.02}
drone:
  model: point_mass             # point_mass | octocopter
  position: [13.0, 12.0, 112.0] # r̂(0); the true r(0) is drawn from N(r̂(0), P_r(0))
  velocity: [0.0, 0.0, 0.0]     # v̂(0); likewise
  initial_cov: {position: [0.9, 0.8, 0.5], velocity: [0.2, 0.2, 0.2]}   # diagonals of P_r(0), P_v(0)
  drag: 0.1                     # C_d, 1/s
  accel_limit: 8.0              # m/s², bound on |u|
  accel_noise_density: 0.05     # m/s²/√Hz per axis
  gps: {rate_hz: 10.0, noise_cov: [[1, 0, 0], [0, 1, 0], [0, 0, 0.8]]}   # R_ε, m²
  target_sensor:                # a downward gimbal-stabilised camera seeing a fiducial on the pad
    kind: camera
    rate_hz: 25.0               # Hz, on every second 50 Hz tick
    latency: 0.05               # s, measurement to guidance
    fov: 60.0                   # deg, full cone about straight down
    min_range: 0.5              # m
    max_range: 30.0             # m
    detection_probability: 0.9  # at boresight, close range
    noise_scale: 1.0            # × σ = z (0.01 + 0.01 |ω|) + 0.02 m
    outlier_rate: 0.0           # false detections per second
mission:
  t_battery_low: 140.0          # t_w: landing starts
  max_touchdown_speed: 1.0      # m/s, relative to the pad, judged at contact
sim:
  duration: 400.0               # s of sim time before the run is called a timeout
  physics_rate_hz: 200
  control_rate_hz: 50
