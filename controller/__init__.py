"""Controller design for the smart brake: augmented model, current estimator, LQR,
w1 low-pass, the design file (contract with the C FMU) and a reference tick.

Public API, by module (the package itself imports nothing, so that reading the design
file, :mod:`.design_file`, does not pay for the design maths)::

    design.design(...) -> Design                 complete design at one shaft speed
    design.design_grid(speeds_rad_s, **inputs)   Phi, Gamma, L_c over a speed grid
    design.interpolate_grid(grid, speed)         the grid interpolation the C FMU uses
    design.Design.to_json(path) / .from_json(path)
    design.load_default_design()                 the shipped controller/default_design.json
    reference.ControllerReference(design).tick(r, p_c, p_o) -> u_v
    cancellation.design_mode2(base, ...)         the mode-2 (w2 cancellation) schedule
"""
