# Estimator test case (not in the problem set): a LEFT-turning loiter (radius -400 m) whose history starts
# late (t = 400..530 s, so q at t = 0 is a 465 s extrapolation), with headings that wrap through ±π
# (the aircraft turns 7.2 rad over the history) and unevenly spaced samples (jitter 0.4 of the spacing).
name: left_late_uneven
seed: 11                       # every random draw of the run derives from it
origin: {lat: 42.2936, lon: -83.7166, alt: 250.0}
aircraft:                       # truth: only the aircraft simulator and the judge read it
  x0: -120.0                    # m, mission frame (x north, y east, z up)
  y0: 340.0
  z0: 100.0
  psi0: 3.0                     # rad, from north towards east
  speed: 22.0                   # m/s
  radius: -400.0                # m, signed: > 0 turns right (clockwise from above)
  pad_offset: 4.0               # z_l, m
  pad_radius: 3.0               # m
  footprint_radius: 15.0        # m
history:                        # the broadcasts before comms loss
  t_start: 400.0                # s
  t_comms_loss: 530.0           # s; nothing is received after it
  samples: 60                   # N, on [t_start, t_comms_loss], jittered
  jitter: 0.4                   # each interior time moves by U(-0.4, 0.4) × the spacing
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
mission:
  t_battery_low: 540.0          # t_w: landing starts
  max_touchdown_speed: 1.0      # m/s, relative to the pad, judged at contact
sim:
  duration: 800.0               # s of sim time before the run is called a timeout
  physics_rate_hz: 200
  control_rate_hz: 50
