# Relative paths resolve against the directory you launch from (Hydra 1.3 does not chdir).
root_dir: .
# Dataset caches and auto-trained predictors; shared by every run launched from here.
cache_dir: ${oc.env:PREDIFLOW_CACHE,.cache/prediflow}
output_dir: ${hydra:runtime.output_dir}
