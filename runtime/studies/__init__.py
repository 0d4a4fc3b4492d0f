"""Studies on a scene: accuracy, the paper's figures, sweep, fit, linearize, stability and charts."""
