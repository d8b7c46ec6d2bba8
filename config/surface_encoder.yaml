# surface_encoder: encodes demonstrations into the surface model (surface/model) on ~/encode,
# from bags, CSVs or passes captured live.
/**:
  ros__parameters:
    demo_bags: [""]            # bag folders of demonstrations ([""] = none)
    demo_csvs: [""]            # CSV demonstrations ([""] = none)
    demo_dir: ""               # encode every bag folder in it ("" = none)
    model_path: surface_model.npz  # where the model is saved (relative to the working directory)
    load_on_start: true        # publish an existing model_path at start
    surface_method: ridge      # see geo-dmp encode --help
    force_method: ridge        # see geo-dmp encode --help
    orientation_method: relative  # see geo-dmp encode --help
    frame_id: world
    capture_pose_topic: tool_pose         # ~/capture_start .. ~/capture_stop record these
    capture_wrench_topic: ft_sensor/wrench
