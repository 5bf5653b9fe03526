_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
max_epochs: 1000
accelerator: auto
devices: 1
precision: 32-true
gradient_clip_val: 1.0
log_every_n_steps: 20
check_val_every_n_epoch: 1
num_sanity_val_steps: 0
# New random training windows every epoch (HRCDataModule.train_dataloader reads the epoch).
reload_dataloaders_every_n_epochs: 1
deterministic: false
enable_model_summary: false
