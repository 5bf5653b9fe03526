csv:
  _target_: prediflow.lit.csv_logger.ResumableCSVLogger
  save_dir: ${paths.output_dir}
  name: csv
  version: ""
