"""What acts: a policy loaded by name (``registry``), the scripted policies (``scripted``), SB3 models
computed the same on every CPU (``portable``), a student's history stack, closing head and
hand-over, residual policies on a scripted base, RLlib checkpoints.  Nothing here measures or
trains; ``agents.evaluation`` and ``agents.training`` build on it."""
