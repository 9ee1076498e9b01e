"""Controllers: one interface (:mod:`.base`) turning an acceleration setpoint plus yaw, or a full
position reference, into a thrust and a body torque; the attitude law is the part that differs
(:mod:`.geometric` default, :mod:`.hierarchical`, :mod:`.passivity`)."""
