"""How well the predictor does: scoring, the closed-loop demo, the paper's tables, accuracy."""
