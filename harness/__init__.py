"""What composes the shared base (roost/), the vehicles (sitl/), the guidance service and the ground
station (gcs/): the `roost` command and its verbs, `roost up`'s launcher, the in-process mission and
its faulty-link variant, campaigns, Monte Carlo and the report. Nothing below imports this package."""
