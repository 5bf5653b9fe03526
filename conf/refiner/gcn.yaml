# GCN refiner of MotionDiff / LTD (coordinates as graph nodes, learnable adjacency); with
# robot_cond=true the robot's coordinates join as extra nodes.
name: gcn
net:
  _target_: prediflow.models.refiners.gcn.GCNRefiner
  hidden: ${size.gcn.hidden}
  num_stage: ${size.gcn.num_stage}
  dropout: ${recipe.gcn.dropout}
