# The scheduled JSBSim loiter in 6 m/s wind and light turbulence (the drone's gusts as in moderate), the
# drone with a downward camera that sees a fiducial on the pad (drone.target_sensor).
name: jsbsim_light_camera
seed: 1                        # every random draw of the run derives from it
origin: {lat: 42.2936, lon: -83.7166, alt: 250.0}
aircraft:                       # truth: only the aircraft simulator and the judge read it
  x0: 500.0                     # m, mission frame (x north, y east, z up): the start on the circle
  y0: 0.0
  z0: 100.0                     # the altitude the autopilot holds
  psi0: 1.5707963               # rad, the ground course at the start, from north towards east
  speed: 33.0                   # m/s, ground speed: the schedule (hold: schedule) flies the circle model at it
  radius: 500.0                 # m, signed: > 0 turns right (clockwise from above)
  pad_offset: 4.0               # m along the body's up axis: the pad banks with the airframe
  pad_radius: 3.0               # m
  footprint_radius: 15.0        # m
  model: jsbsim                 # circle | orbit | drift | jsbsim: a JSBSim airframe under our autopilot
  jsbsim:
    aircraft: J3Cub             # any aircraft the jsbsim package ships
    turbulence: light           # none | light | moderate | severe (MIL-F-8785C)
    max_bank: 30                # deg, the autopilot's bank limit
    hold: schedule              # a position-against-time schedule on the circle, not the airspeed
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
    # m: the pad carries a nested fiducial (a small tag inside the large one, as AprilTag and ArUco
    # precision-landing pads do), decoded down to 0.15 m, so the last drop is blind below 0.225 m
    # instead of 0.75 m (docs/precision_landing.md, "The contact speed in turbulence"); the single tag's
    # 0.5 m stays measurable with --set drone.target_sensor.min_range=0.5
    min_range: 0.15
    max_range: 30.0             # m
    detection_probability: 0.9  # at boresight, close range
    noise_scale: 1.0            # × σ = z (0.01 + 0.01 |ω|) + 0.02 m
    outlier_rate: 0.0           # false detections per second
wind:                           # the air of the whole scenario: the aircraft's mean wind, the drone's wind
  mean: [6.0, 0.0, 0.0]         # m/s, blowing towards the north (from the south)
  gust_std: [2.1, 2.1, 1.5]     # m/s: the drone's gusts, as strong as the aircraft's moderate turbulence at 100 m
  gust_tau: 10.0                # s
guidance:
  estimator: schedule           # the operator knows its aircraft flies the schedule: the circle, yaw crabbed into the wind
  disturbance:                  # the drone's filter carries its gusts' push C_d g as a Gauss-Markov state, fed forward
    tau: [10.0, 10.0, 10.0]     # s: the gusts' correlation time, as the operator knows it
    accel_std: [0.21, 0.21, 0.15]   # m/s²: drone.drag × the gusts' 2.1, 2.1, 1.5 m/s
mission:
  t_battery_low: 140.0          # t_w: landing starts
  max_touchdown_speed: 1.0      # m/s, relative to the pad, judged at contact
sim:
  duration: 240.0               # s of sim time before the run is called a timeout (100 s after t_w)
  physics_rate_hz: 200
  control_rate_hz: 50
