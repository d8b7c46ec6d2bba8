# trajectory_generator: plans a grinding pass (grind/reference) or the coverage passes on the
# encoded surface model. Units: SI (m, m/s, N). Read at each request.
/**:
  ros__parameters:
    feed: 0.02                 # m/s, feed rate along the pass [1e-4, 0.5]
    step: 0.001                # m, sample spacing of the reference [1e-4, 0.01]
    frame_id: world
    model_path: ""             # a surface model file loaded at start ("" = wait for surface/model)
    tool: disc                 # disc | pen: the tool whose footprint coverage uses
    footprint_width: 0.0       # coverage: tool footprint width, m [0, 0.2] (0 = the tool's)
    coverage_width: 0.0        # coverage: rectangle extent across start-goal, m [-2, 2]
                               # (0 = the whole support; negative: to the right)
    edge_margin: -1.0          # coverage: passes stop this short of the support's edge, m [-1, 0.2]
                               # (-1 = a quarter of the support radius)
    min_pass_length: 0.02      # coverage: shortest pass kept, m [0, 2]
    force_mode: field          # field (the encoded force) | mean (the field's mean) | a constant force in N, as text
