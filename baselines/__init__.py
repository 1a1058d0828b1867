"""The paper's analytic controller (IR localisation + PID alignment + stem-length control)."""
