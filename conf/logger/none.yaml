# No experiment logger (metrics.json is still written).
{}
