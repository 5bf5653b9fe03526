# No refiner: the frozen predictor alone (the SwiftDiff row of the tables).
name: none
net: null
