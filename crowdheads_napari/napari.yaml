name: crowdheads
display_name: crowdheads
contributions:
  commands:
    - id: crowdheads.read_scene
      title: Open a crowdheads scene (three camera views)
      python_name: crowdheads_napari._reader:napari_get_reader
    - id: crowdheads.write_points
      title: Save annotations / detections as CSV
      python_name: crowdheads_napari._writer:write_points
    - id: crowdheads.sample_sparse
      title: Synthetic sparse crowd (3 views)
      python_name: crowdheads_napari._sample_data:sample_sparse
    - id: crowdheads.sample_dense
      title: Synthetic dense crowd (3 views)
      python_name: crowdheads_napari._sample_data:sample_dense
    - id: crowdheads.calibration_widget
      title: Calibration
      python_name: crowdheads_napari._widgets.calibration:CalibrationWidget
    - id: crowdheads.detection_widget
      title: Detection and tuning
      python_name: crowdheads_napari._widgets.detection:DetectionWidget
    - id: crowdheads.epipolar_widget
      title: Epipolar inspector
      python_name: crowdheads_napari._widgets.epipolar:EpipolarWidget
    - id: crowdheads.annotation_widget
      title: Annotation and evaluation
      python_name: crowdheads_napari._widgets.annotation:AnnotationWidget
  readers:
    - command: crowdheads.read_scene
      filename_patterns: ["*.toml"]
      accepts_directories: false
  writers:
    - command: crowdheads.write_points
      layer_types: ["points"]
      filename_extensions: [".csv"]
      display_name: crowdheads CSV
  sample_data:
    - key: sparse
      display_name: crowdheads synthetic sparse crowd
      command: crowdheads.sample_sparse
    - key: dense
      display_name: crowdheads synthetic dense crowd
      command: crowdheads.sample_dense
  widgets:
    - command: crowdheads.calibration_widget
      display_name: Calibration
    - command: crowdheads.detection_widget
      display_name: Detection and tuning
    - command: crowdheads.epipolar_widget
      display_name: Epipolar inspector
    - command: crowdheads.annotation_widget
      display_name: Annotation and evaluation
