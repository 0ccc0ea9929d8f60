# xdot <= v_max [rad/s] on the phase velocity (linear as xdot^2 <= v_max^2).
- {name: phase_velocity_limit, v_max: 1.4142135623730951}
